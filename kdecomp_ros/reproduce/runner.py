"""
`kdecomp reproduce`: run the experiments, write CSV + PNG + Markdown per figure/table.

Families of experiments that share data (paper8 offline for Table I and Figs. 2-5, the
tool-use runs of Figs. 7-8) are computed once per invocation and reused.
"""

import json
import os
from pathlib import Path
import platform
import sys
import time
from typing import Callable, List, Optional

from . import plots
from .common import peak_rss_mb
from .gmm import gmm_family
from .offline import OFFLINE_CONFIGS, paper12_offline, paper8_offline
from .online import online_family
from .tables import markdown_table, table1, write_csv, write_markdown

__all__ = ['EXPERIMENTS', 'run_experiments']

EXPERIMENTS = ('table1', 'fig2', 'fig5', 'fig6', 'fig7', 'fig8', 'fig9', 'fig10')

_OFFLINE_COLUMNS = ('model', 'chains', 'split', 'grid', 'nodes', 'samples', 'seeds',
                    'test_size', 'mean_mm', 'mean_mm_seed_std', 'std_mm', 'q95_mm',
                    'q95_mm_seed_std', 'max_mm', 'mean_deg', 'q95_deg', 'fit_seconds',
                    'eval_seconds', 'peak_traced_mb', 'peak_rss_mb')
_OFFLINE_MD = ('model', 'grid', 'samples', 'mean_mm', 'mean_mm_seed_std', 'q95_mm', 'max_mm',
               'mean_deg', 'fit_seconds')
_ONLINE_COLUMNS = ('run', 'deformation', 'chains', 'mode', 'motion', 'samples_seen', 'mean_mm',
                   'mean_mm_seed_std', 'seeds')
_ONLINE_SUMMARY = ('run', 'mode', 'chains', 'motion', 'offline_samples', 'samples', 'seeds',
                   'start_mm',
                   'final_mm', 'final_mm_seed_std', 'final_q95_mm', 'final_mean_deg',
                   'seconds_per_run')
_TABLE1_COLUMNS = ('precision_mm', 'paper_n_s', 'paper_n_d', 'paper_ratio', 'n_s', 'n_d',
                   'ratio', 'n_s_how', 'n_d_how')
_FMT = {'mean_mm': '.4g', 'mean_mm_seed_std': '.2g', 'q95_mm': '.4g', 'max_mm': '.4g',
        'mean_deg': '.3g', 'fit_seconds': '.3g', 'n_s': '.0f', 'n_d': '.0f', 'ratio': '.2f',
        'paper_ratio': '.2f', 'start_mm': '.4g', 'final_mm': '.4g',
        'final_mm_seed_std': '.2g', 'final_q95_mm': '.4g', 'final_mean_deg': '.3g',
        'seconds_per_run': '.2f', 'q95_mm_seed_std': '.2g', 'peak_traced_mb': '.0f',
        'eval_seconds': '.3g'}


class _Context:
    def __init__(self, out: Path, quick: bool, seeds: Optional[int], spacing: str, progress):
        self.out, self.quick, self.seeds, self.spacing = out, quick, seeds, spacing
        self.progress = progress
        self.families = {}
        self.family_seconds = {}
        self.online_cache = {}

    def family(self, name: str, compute: Callable):
        if name not in self.families:
            start = time.perf_counter()
            self.families[name] = compute()
            self.family_seconds[name] = time.perf_counter() - start
        return self.families[name]

    def paper8(self):
        return self.family('paper8_offline', lambda: paper8_offline(
            self.quick, self.spacing, self.seeds, self.progress))

    @property
    def mode(self) -> str:
        return 'quick' if self.quick else 'full'


def _grids_note(rows: List[dict]) -> str:
    parts = []
    for model in ('single', 'decomposition'):
        labels = [r['grid'] for r in rows if r['model'] == model]
        if labels:
            parts.append(f'- {model}: {len(labels)} grids, {labels[0]} ... {labels[-1]} '
                         f'({", ".join(labels)})')
    return 'Grids (nodes per joint; a comma separates the chains):\n\n' + '\n'.join(parts) + '\n'


def _table1(ctx: _Context) -> dict:
    data = ctx.paper8()
    ours = table1(data['rows'], 'mean_mm')
    q95 = table1(data['rows'], 'q95_mm')
    write_csv(ctx.out / 'table1.csv', ours + q95, _TABLE1_COLUMNS + ('metric',))
    plots.plot_table1(ours, ctx.out / 'table1.png',
                      f'Table I: samples to reach a precision, {data["robot"]} ({ctx.mode})')
    headers = ('precision [mm]', 'paper n_s', 'paper n_d', 'paper ratio', 'our n_s', 'our n_d',
               'our ratio', 'n_s from', 'n_d from')
    ratios = [r['ratio'] for r in ours if r['ratio'] is not None]
    write_markdown(ctx.out / 'table1.md', 'Table I: single PSOM vs 2-chain decomposition', [
        f'Robot {data["robot"]}, split {data["split"]}, {data["spacing"]} nodes, '
        f'mode {ctx.mode}. Precision = mean position error on the test set; n_s and n_d are '
        'interpolated log-log on the measured curves (fig2.csv) where they first reach it. '
        "'first point': already reached by the smallest model; 'not reached': beyond the "
        'largest model run. Ratio = ln(n_s)/ln(n_d/2), blank when n_d/2 <= 1.',
        markdown_table(ours, _TABLE1_COLUMNS, headers, _FMT),
        f'Median of our ratios: {sorted(ratios)[len(ratios) // 2]:.2f} over {len(ratios)} '
        'levels.' if ratios else 'No ratio could be computed.',
        'The same with the 95 % quantile as the precision measure:',
        markdown_table(q95, _TABLE1_COLUMNS, headers, _FMT),
    ])
    return {'ratios': ratios}


def _fig2(ctx: _Context) -> dict:
    data = ctx.paper8()
    rows = data['rows']
    write_csv(ctx.out / 'fig2.csv', rows, _OFFLINE_COLUMNS)
    write_csv(ctx.out / 'fig2_seeds.csv', data['raw'])
    name = data['robot']
    plots.plot_offline(rows, ctx.out / 'fig2.png',
                       f'Fig. 2: offline learning, {name}, mean error (log-log)')
    plots.plot_offline(rows, ctx.out / 'fig3.png', 'Fig. 3: the same on a linear scale',
                       logx=False, logy=False)
    plots.plot_offline(rows, ctx.out / 'fig4.png', 'Fig. 4: close-up (linear scale)',
                       logx=False, logy=False, xlim=(0, 7000 if ctx.quick else 50000),
                       ylim=(0, 100 if ctx.quick else 50), label_every=2)
    write_markdown(ctx.out / 'fig2.md', f'Figs. 2-4: offline learning of {name}', [
        f'Mode {ctx.mode}; {rows[0]["seeds"]} seeds (test sets of {rows[0]["test_size"]}); '
        'mean_mm_seed_std is the std over seeds (error bars), std_mm in fig2.csv is the '
        "per-sample std within a test set (the paper's error bars).",
        _grids_note(rows), markdown_table(rows, _OFFLINE_MD, formats=_FMT)])
    return {}


def _fig5(ctx: _Context) -> dict:
    data = ctx.paper8()
    rows = data['rows']
    columns = ('model', 'grid', 'samples', 'q95_mm', 'q95_mm_seed_std', 'mean_mm', 'seeds')
    write_csv(ctx.out / 'fig5.csv', rows, columns)
    plots.plot_offline(rows, ctx.out / 'fig5.png',
                       f'Fig. 5: 95 % quantile of the error, {data["robot"]} (log-log)',
                       metric='q95_mm')
    write_markdown(ctx.out / 'fig5.md', f'Fig. 5: 95 % quantile, {data["robot"]}', [
        f'Mode {ctx.mode}.', markdown_table(rows, columns, formats=_FMT)])
    return {}


def _fig6(ctx: _Context) -> dict:
    data = ctx.family('paper12_offline', lambda: paper12_offline(
        ctx.quick, ctx.spacing, ctx.seeds, ctx.progress))
    rows = data['rows']
    write_csv(ctx.out / 'fig6.csv', rows, _OFFLINE_COLUMNS)
    write_csv(ctx.out / 'fig6_seeds.csv', data['raw'])
    plots.plot_offline(rows, ctx.out / 'fig6.png',
                       f'Fig. 6: {data["robot"]}, single PSOM vs 3-chain decomposition',
                       names={'decomposition': 'decomposition (3 PSOMs, 4+4+4)'})
    single = [r for r in rows if r['model'] == 'single']
    largest = max(single, key=lambda r: r['nodes'])
    cfg = OFFLINE_CONFIGS[('paper12', ctx.mode)]
    memo = (f'Largest single PSOM: grid {largest["grid"]}, {largest["nodes"]} nodes '
            f'({largest["nodes"] * 12 * 8 / 2**20:.0f} MB of weights); peak memory allocated '
            f'during its fit + evaluation (tracemalloc): {largest["peak_traced_mb"]:.0f} MB; '
            f'process peak RSS so far: {largest["peak_rss_mb"]:.0f} MB; fit '
            f'{largest["fit_seconds"]:.1f} s, evaluation of {largest["test_size"]} test '
            f'configurations {largest["eval_seconds"]:.1f} s. The single grids stop at '
            f'{cfg["single"][3]:.0f} nodes.')
    write_markdown(ctx.out / 'fig6.md', f'Fig. 6: {data["robot"]}', [
        f'Mode {ctx.mode}; decomposition split {data["split"]}.', memo, _grids_note(rows),
        markdown_table(rows, _OFFLINE_MD + ('peak_traced_mb',), formats=_FMT)])
    return {'largest_single_nodes': largest['nodes'],
            'largest_single_peak_traced_mb': largest['peak_traced_mb']}


_ONLINE_TITLES = {
    'fig7': ('Fig. 7: paper5, tool 0.4 m, concurrent learning',
             {'single': 'single PSOM (rate 1)', 'decomposition': 'decomposition (0.5/0.5)',
              'decomposition_trajectory': 'decomposition, trajectory'}),
    'fig8': ('Fig. 8: paper5, tool 0.4 m, learning one network only',
             {'n1_only': 'N1 only (Kalman)', 'n2_only': 'N2 only (Kalman)',
              'both': 'both (0.5/0.5)', 'n2_only_trajectory': 'N2 only, trajectory',
              'both_trajectory': 'both, trajectory'}),
    'fig9': ('Fig. 9: paper5, encoders +10 deg, concurrent learning',
             {'single': 'single PSOM (rate 1)', 'decomposition': 'decomposition (0.5/0.5)',
              'decomposition_trajectory': 'decomposition, trajectory'}),
}


def _online(name: str):
    def run(ctx: _Context) -> dict:
        data = online_family(name, ctx.quick, ctx.seeds, ctx.online_cache, ctx.progress)
        title, names = _ONLINE_TITLES[name]
        write_csv(ctx.out / f'{name}.csv', data['rows'], _ONLINE_COLUMNS)
        write_csv(ctx.out / f'{name}_seeds.csv', data['raw'])
        plots.plot_online(data['rows'], ctx.out / f'{name}.png', title, names)
        cfg = data['config']
        write_markdown(ctx.out / f'{name}.md', title, [
            f'Mode {ctx.mode}: {cfg["samples"]} online samples, test error every '
            f'{cfg["eval_every"]}, {cfg["seeds"]} seeds (error bars: std over seeds), test sets '
            f'of {cfg["test_size"]}. Offline start: grid 5 (single 5^5 = 3125 nodes, '
            'decomposition 3+2 joints, 125 + 25 = 150 nodes).',
            markdown_table(data['summary'], _ONLINE_SUMMARY, formats=_FMT)])
        return {s['run']: s['final_mm'] for s in data['summary']}
    return run


def _fig10(ctx: _Context) -> dict:
    data = ctx.family('gmm', lambda: gmm_family(ctx.quick, ctx.seeds, ctx.progress))
    rows = data['rows']
    columns = ('model', 'grid', 'samples', 'components', 'seeds', 'test_size', 'mean_mm',
               'mean_mm_seed_std', 'std_mm', 'q95_mm', 'q95_mm_seed_std', 'mean_deg',
               'fit_seconds')
    write_csv(ctx.out / 'fig10.csv', rows, columns)
    write_csv(ctx.out / 'fig10_seeds.csv', data['raw'])
    sections = [
        f'Mode {ctx.mode}; robot {data["robot"]} (a = 0.1 m, joints in [-22.5, 22.5] deg); '
        f'{data["config"]["seeds"]} seeds. Decomposition: Algorithms 1-2 on equidistant '
        'grids per chain. Single GMM: the same number of uniform random configurations. '
        'Components: one per 16 training samples of each learner (core.gmm.'
        'default_components, 1..128).',
        markdown_table(rows, ('model', 'grid', 'samples', 'components', 'mean_mm',
                              'mean_mm_seed_std', 'q95_mm', 'fit_seconds'), formats=_FMT)]
    if data['sweep']:
        write_csv(ctx.out / 'fig10_components.csv', data['sweep'])
        sections += ['Component-count sweep (seed 0): decomposition on grid 4 per joint '
                     '(256 samples per chain), single GMM on 1250 random samples.',
                     markdown_table(data['sweep'], ('model', 'samples_per_learner',
                                                    'components', 'rule_factor', 'mean_mm',
                                                    'q95_mm', 'fit_seconds'), formats=_FMT)]
    plots.plot_gmm(rows, ctx.out / 'fig10.png',
                   f'Fig. 10: GMM/GMR on {data["robot"]}, single vs 2-chain decomposition')
    write_markdown(ctx.out / 'fig10.md', 'Fig. 10: GMM/GMR', sections)
    return {}


_RUNNERS = {'table1': _table1, 'fig2': _fig2, 'fig5': _fig5, 'fig6': _fig6,
            'fig7': _online('fig7'), 'fig8': _online('fig8'), 'fig9': _online('fig9'),
            'fig10': _fig10}


def _machine() -> dict:
    info = {'python': platform.python_version(), 'platform': platform.platform(),
            'cpus': os.cpu_count()}
    try:
        with open('/proc/cpuinfo') as handle:
            for line in handle:
                if line.startswith('model name'):
                    info['cpu'] = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    return info


def run_experiments(names: List[str], out: Path, quick: bool = False,
                    seeds: Optional[int] = None, spacing: str = 'chebyshev',
                    progress=None, command: Optional[str] = None,
                    label: Optional[str] = None) -> dict:
    """
    Run the named experiments into `out`; returns the summary.

    The summary (command, machine, wall time per experiment) goes to summary_<label>.json
    and .md, label defaulting to the experiment names, so that re-running one experiment
    does not overwrite the record of an `all` run.
    """
    label = label or '_'.join(names)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ctx = _Context(out, quick, seeds, spacing, progress)
    summary = {'command': command or ' '.join(sys.argv), 'mode': ctx.mode,
               'machine': _machine(), 'experiments': {}}
    total = time.perf_counter()
    for name in names:
        start = time.perf_counter()
        result = _RUNNERS[name](ctx)
        seconds = time.perf_counter() - start
        summary['experiments'][name] = {'wall_seconds': seconds, **result}
        if progress:
            progress(f'{name} done in {seconds:.1f} s')
    summary['wall_seconds'] = time.perf_counter() - total
    summary['family_seconds'] = ctx.family_seconds
    summary['peak_rss_mb'] = peak_rss_mb()
    (out / f'summary_{label}.json').write_text(json.dumps(summary, indent=2) + '\n')
    lines = [f'Command: `{summary["command"]}`', '',
             f'Mode: {ctx.mode}; machine: {summary["machine"].get("cpu", "?")}, '
             f'{summary["machine"]["cpus"]} CPUs (shared), Python {summary["machine"]["python"]}.',
             '', '| experiment | wall time [s] |', '|---|---:|']
    for name, info in summary['experiments'].items():
        lines.append(f'| {name} | {info["wall_seconds"]:.1f} |')
    lines.append(f'| total | {summary["wall_seconds"]:.1f} |')
    lines += ['', 'Experiments sharing data are computed once, in the first that needs them '
              '(table1 computes the paper8 sweep for fig2 and fig5; fig7 computes the '
              'tool runs reused by fig8). Shared computations: ' + ', '.join(
                  f'{k} {v:.1f} s' for k, v in ctx.family_seconds.items()) + '.',
              f'Process peak RSS: {summary["peak_rss_mb"]:.0f} MB.', '']
    (out / f'summary_{label}.md').write_text('# Reproduction run\n\n' + '\n'.join(lines))
    return summary
