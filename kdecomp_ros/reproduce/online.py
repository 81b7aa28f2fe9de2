"""
Online adaptation experiments (Section V-B, Figs. 7-9) on paper5.

Every run is `experiments.fit_adapt.adapt_experiment`: offline models of the intact robot
(grid 5: single 5^5 = 3125 nodes, decomposition 3+2 joints, 5^3 + 5^2 = 150 nodes), the
deformation, then online learning (core.online.OnlineLearner: replayed Algorithm 3 with
rates 0.5/0.5 for concurrent, a Kalman step for the one learning chain of n2_only / n1_only)
on the paper's stream of i.i.d. random configurations.  The learner's deformation layer
(core.deformation_layer) is off: it learns a tool or an encoder offset from a few samples
for every model, the single network too, which would hide what the figures compare.
Beside the paper's curves, the '_trajectory' runs learn from a robot moving along a
trajectory (experiments.motion: a new random target every 1.5 s at 1 rad/s per joint,
sampled at 117 Hz).
"""

from typing import Dict, List, Optional

import numpy as np

from .common import Stopwatch
from ..core.robot import load_robot
from ..experiments.fit_adapt import adapt_experiment
from ..experiments.motion import Motion

__all__ = ['ONLINE_CONFIGS', 'ONLINE_RUNS', 'online_family', 'online_runs']

ONLINE_CONFIGS = {
    'full': {'samples': 2000, 'eval_every': 40, 'seeds': 5, 'test_size': 1000},
    'quick': {'samples': 200, 'eval_every': 20, 'seeds': 2, 'test_size': 300},
}

# (run name, deformation, chains, mode, motion) for each figure.
ONLINE_RUNS = {
    'fig7': [('single', 'tool:0.4', 1, 'concurrent', 'random'),
             ('decomposition', 'tool:0.4', 2, 'concurrent', 'random'),
             ('decomposition_trajectory', 'tool:0.4', 2, 'concurrent', 'trajectory')],
    'fig8': [('n1_only', 'tool:0.4', 2, 'n1_only', 'random'),
             ('n2_only', 'tool:0.4', 2, 'n2_only', 'random'),
             ('both', 'tool:0.4', 2, 'concurrent', 'random'),
             ('n2_only_trajectory', 'tool:0.4', 2, 'n2_only', 'trajectory'),
             ('both_trajectory', 'tool:0.4', 2, 'concurrent', 'trajectory')],
    'fig9': [('single', 'encoder:10', 1, 'concurrent', 'random'),
             ('decomposition', 'encoder:10', 2, 'concurrent', 'random'),
             ('decomposition_trajectory', 'encoder:10', 2, 'concurrent', 'trajectory')],
}


def online_family(name: str, quick: bool = False, seeds: Optional[int] = None,
                  cache: Optional[dict] = None, progress=None) -> dict:
    """
    All runs of one online figure; curves averaged over seeds, with the std over seeds.

    `cache` (a dict) shares runs between figures (fig8's 'both' is fig7's decomposition).
    """
    config = ONLINE_CONFIGS['quick' if quick else 'full']
    n_seeds = seeds if seeds else config['seeds']
    cache = {} if cache is None else cache
    rows, raw, summary = [], [], []
    for run_name, deformation, chains, mode, motion in ONLINE_RUNS[name]:
        key = (deformation, chains, mode, motion, n_seeds, quick)
        if key not in cache:
            cache[key] = online_runs(deformation, chains, mode, n_seeds, config, progress,
                                     motion)
        runs = cache[key]
        curves = np.array([r['curve'] for r in runs])      # (seeds, points, 2)
        seen = curves[0, :, 0].astype(int)
        errors = curves[:, :, 1]
        for i, s in enumerate(seen):
            rows.append({'run': run_name, 'deformation': deformation, 'chains': chains,
                         'mode': mode, 'motion': motion, 'samples_seen': int(s),
                         'mean_mm': float(errors[:, i].mean()),
                         'mean_mm_seed_std': float(errors[:, i].std()),
                         'seeds': len(runs)})
            for seed, run in enumerate(runs):
                raw.append({'run': run_name, 'seed': seed, 'samples_seen': int(s),
                            'mean_mm': float(errors[seed, i])})
        summary.append({
            'run': run_name, 'deformation': deformation, 'chains': chains, 'mode': mode,
            'motion': motion, 'grid': runs[0]['grid'],
            'offline_samples': runs[0]['offline_samples'],
            'samples': runs[0]['samples'], 'seeds': len(runs),
            'start_mm': float(errors[:, 0].mean()),
            'final_mm': float(errors[:, -1].mean()),
            'final_mm_seed_std': float(errors[:, -1].std()),
            'final_q95_mm': float(np.mean([r['q95_mm'] for r in runs])),
            'final_mean_deg': float(np.mean([r['mean_deg'] for r in runs])),
            'seconds_per_run': float(np.mean([r['wall_seconds'] for r in runs])),
        })
    return {'rows': rows, 'raw': raw, 'summary': summary, 'config': dict(config, seeds=n_seeds)}


def online_runs(deformation: str, chains: int, mode: str, n_seeds: int, config: dict,
                progress=None, motion: str = 'random') -> List[Dict]:
    """adapt_experiment on paper5 for seeds 0..n_seeds-1 (test set and stream per seed)."""
    robot = load_robot('paper5')
    runs = []
    for seed in range(n_seeds):
        with Stopwatch() as watch:
            result = adapt_experiment(robot, deformation, mode=mode, samples=config['samples'],
                                      chains=chains, grid='5', eval_every=config['eval_every'],
                                      test_size=config['test_size'], seed=seed,
                                      motion=Motion(motion),
                                      online={'deformation_layer': False})
        result['wall_seconds'] = watch.seconds
        runs.append(result)
        if progress:
            progress(f'paper5 {deformation} chains={chains} {mode} {motion} seed {seed}: '
                     f'{result["curve"][0][1]:.4g} -> {result["mean_mm"]:.4g} mm '
                     f'({watch.seconds:.1f} s)')
    return runs
