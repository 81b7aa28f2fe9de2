"""
Offline learning experiments (Section V-A): single PSOM vs decomposition over grids.

`offline_sweep` fits one model per grid with Algorithms 1-2 (the single network is the
one-chain case), evaluates it on one test set per seed and returns plain rows.  The grids
come from `common.grid_ladder`: uniform grids and the mixed grids between them.
"""

from typing import Dict, List, Optional, Sequence

import numpy as np

from .common import (BatchedArm, grid_label, grid_ladder, interleaved_order, peak_rss_mb,
                     Stopwatch, test_sets, TracedPeak)
from ..contract import ERROR_KEYS
from ..core.decomposition import split_chains
from ..core.factory import make_decomposition
from ..core.metrics import summarize
from ..core.recipes import recipe_rng, train_offline
from ..core.robot import load_robot, Robot

__all__ = ['OFFLINE_CONFIGS', 'offline_sweep', 'paper8_offline', 'paper12_offline']

# Grid ladders of the experiments: (gmin, gmax, step, max_nodes) per model and mode.
OFFLINE_CONFIGS = {
    ('paper8', 'full'): {'single': (1, 5, 1, 390625), 'decomposition': (1, 7, 1, None),
                         'chains': 2, 'seeds': 5, 'test_size': 1000},
    ('paper8', 'quick'): {'single': (1, 3, 2, 6561), 'decomposition': (1, 4, 2, None),
                          'chains': 2, 'seeds': 2, 'test_size': 500},
    ('paper12', 'full'): {'single': (1, 4, 2, 1_000_000), 'decomposition': (1, 6, 2, None),
                          'chains': 3, 'seeds': 3, 'test_size': 1000},
    ('paper12', 'quick'): {'single': (1, 2, 3, 4096), 'decomposition': (1, 3, 3, None),
                           'chains': 3, 'seeds': 2, 'test_size': 300},
}


def offline_sweep(robot: Robot, model: str, sizes: Sequence[int], grids: Sequence[Sequence[int]],
                  seeds: Sequence[int], test_size: int = 1000, spacing: str = 'chebyshev',
                  progress=None) -> Dict[str, List[dict]]:
    """
    Fit a PSOM decomposition with chain lengths `sizes` on every grid; evaluate per seed.

    Returns {'rows': one aggregated row per grid, 'raw': one row per grid and seed}.
    Error bars: `*_seed_std` is the std over the seeds' test sets; `std_mm` is the std of
    the per-sample error within a test set (the paper's error bars), averaged over seeds.
    """
    tests = test_sets(robot, seeds, test_size)
    rows, raw = [], []
    for grid in grids:
        decomp = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, grid,
                                    split=sizes, spacing=spacing)
        arm = BatchedArm(robot)
        per_seed = []
        with TracedPeak() as mem:
            with Stopwatch() as fit_watch:
                report = train_offline(decomp, arm, recipe_rng(seeds[0]))
            eval_seconds = []
            for seed, (q, T) in zip(seeds, tests):
                with Stopwatch() as watch:
                    pred = decomp.predict(q)
                eval_seconds.append(watch.seconds)
                stats = summarize(pred, T)
                per_seed.append(stats)
                raw.append({'model': model, 'grid': grid_label(grid, sizes),
                            'samples': report.samples, 'seed': seed, **stats})
        row = {
            'model': model, 'chains': len(sizes), 'split': '+'.join(map(str, sizes)),
            'grid': grid_label(grid, sizes), 'nodes': int(sum(c.size for c in decomp.chains)),
            'samples': report.samples, 'seeds': len(seeds), 'test_size': test_size,
        }
        for key in ERROR_KEYS:
            values = np.array([s[key] for s in per_seed])
            row[key] = float(values.mean())
            if key in ('mean_mm', 'q95_mm'):
                row[key + '_seed_std'] = float(values.std())
        row['fit_seconds'] = fit_watch.seconds
        row['eval_seconds'] = float(np.median(eval_seconds))
        row['peak_traced_mb'] = mem.peak_mb
        row['peak_rss_mb'] = peak_rss_mb()
        rows.append(row)
        if progress:
            progress(f'{robot.name} {model} {row["grid"]}: {row["samples"]} samples, '
                     f'mean {row["mean_mm"]:.4g} mm, fit {row["fit_seconds"]:.2f} s, '
                     f'peak {row["peak_traced_mb"]:.0f} MB')
        del decomp, arm
    return {'rows': rows, 'raw': raw}


def _family(robot_name: str, quick: bool, spacing: str, seeds: Optional[int], progress):
    config = OFFLINE_CONFIGS[(robot_name, 'quick' if quick else 'full')]
    robot = load_robot(robot_name)
    sizes = split_chains(robot.n, config['chains'])
    order = interleaved_order(sizes)
    seed_list = list(range(seeds if seeds else config['seeds']))
    out = {'robot': robot.name, 'preset': robot_name, 'split': sizes, 'rows': [], 'raw': [],
           'spacing': spacing}
    for model, chain_sizes in (('single', [robot.n]), ('decomposition', sizes)):
        gmin, gmax, step, max_nodes = config[model]
        grids = grid_ladder(robot.n, gmin, gmax, order, max_nodes or np.inf, step)
        part = offline_sweep(robot, model, chain_sizes, grids, seed_list, config['test_size'],
                             spacing, progress)
        out['rows'] += part['rows']
        out['raw'] += part['raw']
    return out


def paper8_offline(quick: bool = False, spacing: str = 'chebyshev', seeds: Optional[int] = None,
                   progress=None) -> dict:
    """Figs. 2-5 and Table I: paper8, single PSOM vs 2-chain decomposition."""
    return _family('paper8', quick, spacing, seeds, progress)


def paper12_offline(quick: bool = False, spacing: str = 'chebyshev', seeds: Optional[int] = None,
                    progress=None) -> dict:
    """Fig. 6: paper12, single PSOM vs recursive 3-chain decomposition (4+4+4)."""
    return _family('paper12', quick, spacing, seeds, progress)
