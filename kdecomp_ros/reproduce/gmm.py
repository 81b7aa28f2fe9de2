"""
Fig. 10 (Section V-C): GMM/GMR on paper8_gmm, single GMM vs 2-chain GMM decomposition.

The decomposition is trained by Algorithms 1-2 on PSOM-like (equidistant) grids per chain,
as in the paper.  An 8-joint grid cannot hit the decomposition's sample counts (2^8 = 256 is
already the smallest grid with two nodes per joint), so the single GMM learns from the same
number of uniform random configurations instead.  Component counts follow
core.gmm.default_components: one component per 16 training samples of a learner, at least 1
and at most 128 (EM is O(N K D^2)); the full run also sweeps K around that rule.
"""

from typing import Optional, Sequence

import numpy as np

from .common import BatchedArm, grid_label, grid_ladder, interleaved_order, Stopwatch, test_sets
from ..contract import ERROR_KEYS
from ..core.decomposition import Decomposition, split_chains
from ..core.factory import make_decomposition
from ..core.gmm import default_components, GMMLearner
from ..core.metrics import summarize
from ..core.recipes import recipe_rng, train_offline
from ..core.robot import load_robot

__all__ = ['GMM_CONFIGS', 'gmm_family']

GMM_CONFIGS = {
    'full': {'ladder': (2, 5, 4), 'single_extra': [2500], 'seeds': 3, 'test_size': 1000,
             'sweep': True},
    'quick': {'ladder': (2, 3, 8), 'single_extra': [], 'seeds': 1, 'test_size': 300,
              'sweep': False},
}


def _aggregate(model, label, samples, components, per_seed, seconds, test_size):
    row = {'model': model, 'grid': label, 'samples': int(samples), 'components': components,
           'seeds': len(per_seed), 'test_size': test_size}
    for key in ERROR_KEYS:
        values = np.array([s[key] for s in per_seed])
        row[key] = float(values.mean())
        if key in ('mean_mm', 'q95_mm'):
            row[key + '_seed_std'] = float(values.std())
    row['fit_seconds'] = float(np.mean(seconds))
    return row


def _decomposition(robot, grid, sizes, seed, components=None):
    decomp = make_decomposition('gmm', robot.joint_names, robot.lower, robot.upper, grid,
                                split=sizes, components=components, seed=seed)
    with Stopwatch() as watch:
        report = train_offline(decomp, BatchedArm(robot), recipe_rng(seed))
    return decomp, report.samples, watch.seconds


def _single(robot, n_samples, seed, components=None):
    q = robot.random_configurations(n_samples, np.random.default_rng(10_000 + seed))
    learner = GMMLearner(robot.lower, robot.upper, [1] * robot.n, components=components,
                         seed=seed)
    with Stopwatch() as watch:
        learner.fit(q, robot.fk(q))
    return Decomposition([learner], (robot.lower + robot.upper) / 2, robot.joint_names), \
        watch.seconds


def gmm_family(quick: bool = False, seeds: Optional[int] = None, progress=None,
               sweep_components: Optional[Sequence[float]] = None) -> dict:
    """Learning curves of both models, and (full run) a component-count sweep."""
    config = GMM_CONFIGS['quick' if quick else 'full']
    robot = load_robot('paper8_gmm')
    sizes = split_chains(robot.n, 2)
    seed_list = list(range(seeds if seeds else config['seeds']))
    tests = test_sets(robot, seed_list, config['test_size'])
    gmin, gmax, step = config['ladder']
    grids = grid_ladder(robot.n, gmin, gmax, interleaved_order(sizes), step=step)
    rows, raw = [], []
    totals = []
    for grid in grids:
        label = grid_label(grid, sizes)
        per_seed, seconds = [], []
        for seed, (q, T) in zip(seed_list, tests):
            decomp, samples, secs = _decomposition(robot, grid, sizes, seed)
            stats = summarize(decomp.predict(q), T)
            per_seed.append(stats)
            seconds.append(secs)
            raw.append({'model': 'decomposition', 'grid': label, 'samples': samples,
                        'seed': seed, **stats})
        comps = '+'.join(str(c.gmm.n_components) for c in decomp.chains)
        rows.append(_aggregate('decomposition', label, samples, comps, per_seed, seconds,
                               config['test_size']))
        totals.append(samples)
        if progress:
            progress(f'gmm decomposition {label}: {samples} samples, K={comps}, '
                     f'mean {rows[-1]["mean_mm"]:.4g} mm')
    for n_samples in sorted(set(totals) | set(config['single_extra'])):
        per_seed, seconds = [], []
        for seed, (q, T) in zip(seed_list, tests):
            model, secs = _single(robot, n_samples, seed)
            stats = summarize(model.predict(q), T)
            per_seed.append(stats)
            seconds.append(secs)
            raw.append({'model': 'single', 'grid': 'random', 'samples': n_samples,
                        'seed': seed, **stats})
        rows.append(_aggregate('single', 'random', n_samples,
                               str(model.chains[0].gmm.n_components), per_seed, seconds,
                               config['test_size']))
        if progress:
            progress(f'gmm single {n_samples} random samples: mean {rows[-1]["mean_mm"]:.4g} mm')
    sweep = []
    if config['sweep']:
        factors = sweep_components or (0.25, 0.5, 1.0, 2.0, 4.0)
        q, T = tests[0]
        grid = [4] * robot.n
        chain_samples = 4 ** sizes[0]
        n_single = 1250
        for factor in factors:
            k = max(1, int(round(default_components(chain_samples) * factor)))
            decomp, samples, secs = _decomposition(robot, grid, sizes, 0, components=k)
            sweep.append({'model': 'decomposition', 'samples': samples,
                          'samples_per_learner': chain_samples, 'components': k,
                          'rule_factor': factor, 'fit_seconds': secs,
                          **summarize(decomp.predict(q), T)})
            k = max(1, int(round(n_single / 16 * factor)))
            if k <= 160:
                model, secs = _single(robot, n_single, 0, components=k)
                sweep.append({'model': 'single', 'samples': n_single,
                              'samples_per_learner': n_single, 'components': k,
                              'rule_factor': factor, 'fit_seconds': secs,
                              **summarize(model.predict(q), T)})
            if progress:
                progress(f'gmm component sweep factor {factor}: {sweep[-1]}')
    return {'robot': robot.name, 'split': sizes, 'rows': rows, 'raw': raw, 'sweep': sweep,
            'config': dict(config, seeds=len(seed_list))}
