"""
Benchmarks of kdecomp_ros (`make bench`): sample efficiency, compute cost and how it grows.

Prints Markdown tables and writes them to docs/BENCHMARKS.md (or --out), keeping the
file's `## Driver rates` section (benchmarks/throughput.py, written from a live run).
Timings are medians of repeated runs on this (shared, 2-core) machine; nothing here is
asserted.
"""

import argparse
import json
import os
from pathlib import Path
import platform
import subprocess
import sys
import time

from kdecomp_ros.core.decomposition import split_chains
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.recipes import recipe_rng, train_offline
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import learn_sample
from kdecomp_ros.reproduce.common import (BatchedArm, grid_ladder, interleaved_order,
                                          TracedPeak)
from kdecomp_ros.reproduce.offline import offline_sweep
from kdecomp_ros.reproduce.tables import markdown_table, samples_at_precision
import numpy as np
from timing import median_seconds

ROOT = Path(__file__).resolve().parents[1]

# Run in a fresh interpreter so that its peak RSS belongs to this one model alone.
# VmHWM (not ru_maxrss, which Linux carries over from the parent across fork and exec).
_MEMORY_PROBE = """
import json, sys
def hwm_mb():
    with open('/proc/self/status') as handle:
        return next(int(l.split()[1]) for l in handle if l.startswith('VmHWM')) / 1024
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.reproduce.offline import offline_sweep
robot = load_robot(sys.argv[1])
grid = [int(g) for g in sys.argv[2].split(',')]
base = hwm_mb()
row = offline_sweep(robot, 'single', [robot.n], [grid], [0], int(sys.argv[3]))['rows'][0]
row['baseline_rss_mb'] = base
row['peak_rss_mb'] = hwm_mb()
print(json.dumps(row))
"""


def _model(robot, grid, chains):
    sizes = split_chains(robot.n, chains)
    return make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, grid,
                              split=sizes)


def _fitted(robot, grid, chains):
    model = _model(robot, grid, chains)
    train_offline(model, BatchedArm(robot), recipe_rng(0))
    return model


def sample_efficiency(quick: bool) -> list:
    """Count the samples to reach 10, 1 and 0.3 mm mean error on paper8, single vs 2 chains."""
    robot = load_robot('paper8')
    sizes = split_chains(robot.n, 2)
    order = interleaved_order(sizes)
    ladders = {'single': ([robot.n], grid_ladder(robot.n, 3, 4 if quick else 5, order,
                                                 390625)),
               'decomposition': (sizes, grid_ladder(robot.n, 3, 5 if quick else 6, order))}
    curves = {}
    for model, (chain_sizes, grids) in ladders.items():
        rows = offline_sweep(robot, model, chain_sizes, grids, [0], 1000)['rows']
        curves[model] = ([r['samples'] for r in rows], [r['mean_mm'] for r in rows])
    out = []
    for precision in (10.0, 1.0, 0.3):
        n_s, how_s = samples_at_precision(*curves['single'], precision)
        n_d, how_d = samples_at_precision(*curves['decomposition'], precision)
        out.append({'precision_mm': precision, 'single_samples': n_s, 'single_how': how_s,
                    'decomposition_samples': n_d, 'decomposition_how': how_d,
                    'ratio': (n_s / n_d) if n_s and n_d else None})
    return out


def compute(quick: bool, repeats: int) -> dict:
    """FK query vs analytic FK, Algorithm 3 update time, offline fit time, peak memory."""
    results = {'query': [], 'update': [], 'fit': []}
    paper8 = load_robot('paper8')
    q = paper8.random_configurations(1000, np.random.default_rng(0))
    analytic = median_seconds(lambda: paper8.fk(q), repeats)
    for chains, grid in ((2, '5'), (1, '4' if quick else '5')):
        model = _fitted(paper8, grid, chains)
        learned = median_seconds(lambda: model.predict(q), max(3, repeats // 3)
                                 if chains == 1 else repeats)
        results['query'].append({
            'robot': paper8.name, 'chains': chains, 'grid': grid, 'batch': len(q),
            'learned_ms': learned * 1e3, 'analytic_ms': analytic * 1e3,
            'ratio': learned / analytic})
    paper5 = load_robot('paper5')
    stream = paper5.random_configurations(500 if quick else 2000, np.random.default_rng(1))
    deformed = paper5.with_tool([0.4, 0.0, 0.0])
    T_stream = deformed.fk(stream)
    for chains, mode in ((2, 'concurrent'), (2, 'n2_only'), (1, 'concurrent')):
        model = _fitted(paper5, '5', chains)
        times = []
        for qi, Ti in zip(stream, T_stream):
            start = time.perf_counter()
            learn_sample(model, qi, Ti, mode)
            times.append(time.perf_counter() - start)
        times = np.array(times) * 1e6
        results['update'].append({'robot': paper5.name, 'chains': chains, 'grid': '5',
                                  'mode': mode, 'updates': len(times),
                                  'median_us': float(np.median(times)),
                                  'p90_us': float(np.quantile(times, 0.9)),
                                  'target_us': 200 if chains == 2 and mode == 'concurrent'
                                  else None})
    for chains in (2, 1):
        fit_repeats = 3 if chains == 1 else repeats
        seconds = median_seconds(lambda: train_offline(_model(paper8, '5', chains),
                                                       BatchedArm(paper8), recipe_rng(0)),
                                 fit_repeats)
        results['fit'].append({'robot': paper8.name, 'chains': chains, 'grid': '5',
                               'samples': 1250 if chains == 2 else 390625,
                               'fit_s': seconds})
    largest = ('paper8', '5') if quick else ('paper12', '4,4,3,3,3,3,3,3,3,3,3,3')
    probe = subprocess.run([sys.executable, '-c', _MEMORY_PROBE, largest[0], largest[1],
                            '200' if quick else '1000'], capture_output=True, text=True,
                           check=True)
    row = json.loads(probe.stdout)
    results['memory'] = {key: row[key] for key in (
        'grid', 'nodes', 'test_size', 'fit_seconds', 'eval_seconds', 'peak_traced_mb',
        'baseline_rss_mb', 'peak_rss_mb')}
    results['memory']['robot'] = largest[0]
    results['memory']['weights_mb'] = row['nodes'] * 12 * 8 / 2 ** 20
    return results


def growth(quick: bool, repeats: int) -> list:
    """Time and memory vs number of joints (5, 8, 12) and grid size, single vs 2 chains."""
    out = []
    grids = (3, 4) if quick else (3, 4, 5)
    for name in ('paper5', 'paper8', 'paper12'):
        robot = load_robot(name)
        q = robot.random_configurations(1000, np.random.default_rng(0))
        sample_q, sample_T = q[0], robot.fk(q[:1])[0]
        for chains in (1, 2, 3):
            if chains == 3 and robot.n != 12:
                continue
            for g in grids:
                nodes = sum(g ** s for s in split_chains(robot.n, chains))
                if nodes > (1e5 if quick else 6e5):
                    out.append({'robot': name, 'joints': robot.n, 'chains': chains,
                                'grid': g, 'nodes': nodes, 'skipped': 'too large'})
                    continue
                with TracedPeak() as mem:
                    start = time.perf_counter()
                    model = _fitted(robot, g, chains)
                    fit_s = time.perf_counter() - start
                    query = median_seconds(lambda: model.predict(q),
                                           1 if nodes > 1e5 else repeats)
                update = median_seconds(
                    lambda: learn_sample(model, sample_q, sample_T, 'concurrent'), repeats * 4)
                out.append({'robot': name, 'joints': robot.n, 'chains': chains, 'grid': g,
                            'nodes': nodes, 'weights_mb': nodes * 12 * 8 / 2 ** 20,
                            'fit_s': fit_s, 'query_1000_ms': query * 1e3,
                            'update_us': update * 1e6, 'peak_traced_mb': mem.peak_mb})
    return out


def _machine() -> str:
    cpu = '?'
    try:
        with open('/proc/cpuinfo') as handle:
            cpu = next(line.split(':', 1)[1].strip() for line in handle
                       if line.startswith('model name'))
    except (OSError, StopIteration):
        pass
    load = ', '.join(f'{v:.1f}' for v in os.getloadavg())
    return (f'{cpu}, {os.cpu_count()} CPUs (shared with other jobs; load average at the end '
            f'{load}), Python '
            f'{platform.python_version()}, numpy {np.__version__}, {platform.platform()}')


_FMT = {'learned_ms': '.3g', 'analytic_ms': '.3g', 'ratio': '.3g', 'median_us': '.0f',
        'p90_us': '.0f', 'fit_s': '.3g', 'query_1000_ms': '.3g', 'update_us': '.0f',
        'peak_traced_mb': '.0f', 'weights_mb': '.2f', 'single_samples': '.0f',
        'decomposition_samples': '.0f'}


# The heading of the driver-rate section (benchmarks/throughput.py, a live graph that this
# script does not run): written by hand from a throughput run, kept when the report is rewritten.
KEPT = '## Driver rates'


def kept_sections(path: Path) -> str:
    """Return the part of an existing report from the KEPT heading on ('' when none)."""
    text = path.read_text() if path.exists() else ''
    at = text.find('\n' + KEPT)
    return '' if at < 0 else text[at:]


def report(efficiency, comp, grow, seconds, quick) -> str:
    """Format all benchmark results as a Markdown report."""
    mem = comp['memory']
    lines = [
        '# Benchmarks', '',
        f'Command: `make bench` (`.venv/bin/python benchmarks/run_all.py'
        f'{" --quick" if quick else ""}`), wall time {seconds:.0f} s, '
        f'{time.strftime("%Y-%m-%d")}.', '', f'Machine: {_machine()}.', '',
        'Timings are medians of repeated runs; the machine is shared, so expect noise of '
        'tens of percent. Nothing here is asserted in tests.', '',
        '## Sample efficiency (paper8, mean position error, 1000-point test set)', '',
        'Samples (observed poses) to reach each precision, interpolated log-log on the '
        'measured curves of mixed grids (Chebyshev nodes).', '',
        markdown_table(efficiency, ('precision_mm', 'single_samples', 'decomposition_samples',
                                    'ratio', 'single_how', 'decomposition_how'),
                       ('precision [mm]', 'single', 'decomposition (2 chains)',
                        'single / decomposition', 'single from', 'decomposition from'), _FMT),
        '## Compute', '',
        '### Learned FK batch query vs analytic FK (same batch of 1000, same run)', '',
        markdown_table(comp['query'], ('robot', 'chains', 'grid', 'batch', 'learned_ms',
                                       'analytic_ms', 'ratio'), formats=_FMT),
        '### Online update (Algorithm 3 and variants), per sample, paper5 grid 5', '',
        'Target: <= 200 us for Algorithm 3 on the 2-chain model.', '',
        markdown_table(comp['update'], ('robot', 'chains', 'grid', 'mode', 'updates',
                                        'median_us', 'p90_us', 'target_us'), formats=_FMT),
        '### Offline fit (Algorithms 1-2 incl. simulated observations), paper8 grid 5', '',
        markdown_table(comp['fit'], ('robot', 'chains', 'grid', 'samples', 'fit_s'),
                       formats=_FMT),
        '### Peak memory of the largest single PSOM', '',
        f'{mem["robot"]}, grid {mem["grid"]}: {mem["nodes"]} nodes, weights '
        f'{mem["weights_mb"]:.0f} MB. Fit {mem["fit_seconds"]:.1f} s, evaluation of '
        f'{mem["test_size"]} test configurations {mem["eval_seconds"]:.1f} s. Peak memory '
        f'allocated during fit + evaluation (tracemalloc): {mem["peak_traced_mb"]:.0f} MB; '
        f'peak RSS of the probe process: {mem["peak_rss_mb"]:.0f} MB (of which '
        f'{mem["baseline_rss_mb"]:.0f} MB interpreter and imports). The batching that '
        'bounds it: forward kinematics in batches of 32768 configurations, PSOM '
        'evaluation in batches of at most 2^23 intermediate elements (core.psom).', '',
        '## How cost grows with joints and grid size', '',
        'Fit = Algorithms 1-2 with simulated observations; query = learned FK of 1000 '
        'configurations; update = one Algorithm-3 step (concurrent); peak = tracemalloc '
        'peak during fit + query. Chains split by the ceil rule (12 joints, 2 chains: 6+6).',
        '', markdown_table(grow, ('robot', 'joints', 'chains', 'grid', 'nodes', 'weights_mb',
                                  'fit_s', 'query_1000_ms', 'update_us', 'peak_traced_mb',
                                  'skipped'), formats=_FMT),
    ]
    return '\n'.join(lines) + '\n'


def main() -> int:
    """Run every benchmark, print the report and write it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='smaller, for a smoke test')
    parser.add_argument('--repeats', type=int, default=9, help='repeats per timing')
    parser.add_argument('--out', default=str(ROOT / 'docs' / 'BENCHMARKS.md'))
    parser.add_argument('--json', help='also write the raw numbers to this JSON file')
    args = parser.parse_args()
    start = time.perf_counter()
    efficiency = sample_efficiency(args.quick)
    comp = compute(args.quick, args.repeats)
    grow = growth(args.quick, args.repeats)
    text = report(efficiency, comp, grow, time.perf_counter() - start, args.quick)
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + kept_sections(out))
    if args.json:
        Path(args.json).write_text(json.dumps({'efficiency': efficiency, 'compute': comp,
                                               'growth': grow}, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
