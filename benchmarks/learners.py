"""
Compare every learner (psom, gmm, trig, dh) and the peers on one run: docs/LEARNERS.md.

The peers are what a user would try instead on recorded (q, pose) pairs: scikit-learn's
Gaussian process (ARD RBF kernel) and MLP (128, 128) regressors of the position, trained
on uniform random configurations (a dev/benchmark dependency, requirements-dev.txt).

Usage: .venv/bin/python benchmarks/learners.py [--write]

Prints Markdown tables; with --write, replaces the generated block of docs/LEARNERS.md
(between the learners-tables markers).  Everything is seeded; timings are medians on this
shared 2-core machine and only indicative.  Nothing here is asserted (the tests do that).
"""

import argparse
from pathlib import Path
import sys
import time

from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.ik import solve_ik
from kdecomp_ros.core.metrics import pose_errors
from kdecomp_ros.core.recipes import recipe_rng, train_offline
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import learn_sample
from kdecomp_ros.core.trig_from_motion import fit_trig_from_motion
from kdecomp_ros.experiments.dh_calibration import calibrate_dh, DeformedRobot, robot_with_offsets
from kdecomp_ros.experiments.fit_adapt import (adapt_experiment, evaluate, evaluation_set,
                                               fit_experiment, parse_deformation)
import numpy as np
from sklearn.compose import TransformedTargetRegressor
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, RBF
from sklearn.neural_network import MLPRegressor
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from timing import median_seconds

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / 'docs' / 'LEARNERS.md'
BEGIN, END = '<!-- learners-tables:begin -->', '<!-- learners-tables:end -->'
LEARNERS = ('psom', 'gmm', 'trig', 'dh')
# Grids tried for "samples to 1 mm" (paper8, 2 chains); gmm stops earlier (EM cost).
LADDER = {'psom': (3, 4, 5, 6), 'gmm': (3, 4, 5), 'trig': (3,), 'dh': (3,)}
NOISE = {'noise_position_mm': 1.0, 'noise_orientation_deg': 0.5}
ADAPT_SAMPLES = 1000
# Peers: sample counts (uniform random configurations of paper8), GP only up to 1250 (its
# cost grows as the cube of the samples).
PEER_SAMPLES = (162, 1250, 5000, 20000)
GP_SAMPLES = 1250
# Our 2-chain PSOM at the grids with these sample counts (paper8: 162 = grid 3, 1250 = 5).
PSOM_GRIDS = {162: 3, 1250: 5}
DEFORMATIONS = (('tool:0.4', 'n2_only'), ('encoder:10', 'concurrent'))


def _table(header, rows) -> str:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(str(c) for c in row) + ' |' for row in rows]
    return '\n'.join(lines)


def _fmt(x: float) -> str:
    return f'{x:.2g}' if x < 0.01 else f'{x:.3g}'


def _perturbed(paper8):
    """Paper8 with seeded DH offsets (5 mm, 1 deg) and a tool offset: dh's clean truth."""
    rng = np.random.default_rng(5)
    n = paper8.n
    x = np.concatenate([rng.normal(0, 0.005, n), rng.normal(0, np.radians(1), n),
                        rng.normal(0, 0.005, n), rng.normal(0, np.radians(1), n),
                        [0.01, -0.02, 0.03]])
    return robot_with_offsets(paper8, x)


def samples_to_one_mm(paper8):
    """First grid of the ladder whose mean error is <= 1 mm on the perturbed truth."""
    truth = _perturbed(paper8)
    out = {}
    for learner in LEARNERS:
        best = None
        for g in LADDER[learner]:
            r = fit_experiment(paper8, learner, grid=str(g), chains=2, seed=0, truth=truth)
            best = (r['samples'], r['mean_mm'], g)
            if r['mean_mm'] <= 1.0:
                break
        out[learner] = best
    return out


def dh_random(paper8, counts=(3, 5, 10, 20)):
    """Mean error of DH calibration from a few random configurations (perturbed truth)."""
    truth = _perturbed(paper8)
    q_test = paper8.random_configurations(1000, np.random.default_rng(0))
    out = []
    for m in counts:
        q = paper8.random_configurations(m, np.random.default_rng(6))
        calib = calibrate_dh(paper8, q, truth.fk(q))
        out.append((m, evaluate(calib, q_test, truth.fk(q_test))['mean_mm']))
    return out


def noise_errors(paper8):
    """Mean error with 1 mm / 0.5 deg pose noise on the grid-5 sweeps (1250 samples)."""
    out = {}
    for learner in LEARNERS:
        spacing = 'equidistant' if learner == 'trig' else None
        r = fit_experiment(paper8, learner, grid='5', chains=2, seed=0, spacing=spacing,
                           **NOISE)
        out[learner] = (r['samples'], r['mean_mm'])
    best = fit_experiment(paper8, 'trig', grid='6,6,6,6,5,5,5,5', chains=2, seed=0,
                          spacing='equidistant', **NOISE)
    return out, (best['samples'], best['mean_mm'])


def _dh_adapt(paper5, deformation, samples):
    """Batch re-calibration of the nominal DH model on the first `samples` stream poses."""
    deformed = parse_deformation(deformation)(paper5)
    q_test = paper5.random_configurations(1000, np.random.default_rng(0))
    stream = paper5.random_configurations(samples, np.random.default_rng(1))
    calib = calibrate_dh(paper5, stream, deformed.fk(stream))
    return evaluate(calib, q_test, deformed.fk(q_test))['mean_mm']


def adaptation(paper5):
    """Mean error after ADAPT_SAMPLES online samples, per deformation (paper5, Sec. V-B)."""
    out = {}
    for deformation, mode in DEFORMATIONS:
        for learner in ('psom', 'trig'):
            r = adapt_experiment(paper5, deformation, mode, ADAPT_SAMPLES, learner=learner,
                                 eval_every=250, seed=0)
            curve = {int(s): e for s, e in r['curve']}
            out[learner, deformation] = (curve[250], curve[1000])
        out['dh', deformation] = (_dh_adapt(paper5, deformation, 20),
                                  _dh_adapt(paper5, deformation, 100))
    return out


def timings(paper5, paper8):
    """Query (1000 configurations, paper8 grid-5 models) and update times (paper5)."""
    q = paper8.random_configurations(1000, np.random.default_rng(2))
    query, update = {}, {}
    for learner in ('psom', 'gmm', 'trig'):
        model = make_decomposition(learner, paper8.joint_names, paper8.lower, paper8.upper, 5)
        train_offline(model, SimulatedArm(paper8), recipe_rng(0))
        query[learner] = median_seconds(lambda: model.predict(q)) / len(q)
    truth = robot_with_offsets(paper8, np.zeros(4 * paper8.n + 3))
    query['dh'] = median_seconds(lambda: truth.fk(q)) / len(q)
    stream = paper5.random_configurations(300, np.random.default_rng(3))
    T = paper5.with_tool([0.1, 0, 0]).fk(stream)
    for learner in ('psom', 'trig'):
        model = make_decomposition(learner, paper5.joint_names, paper5.lower, paper5.upper, 5)
        train_offline(model, SimulatedArm(paper5), recipe_rng(0))
        start = time.perf_counter()
        for qi, Ti in zip(stream, T):
            learn_sample(model, qi, Ti, 'concurrent')
        update[learner] = (time.perf_counter() - start) / len(stream)
    update['dh'] = median_seconds(lambda: calibrate_dh(paper5, stream[:100], T[:100]), 3)
    return query, update


def ik_errors(paper8, goals: int = 200):
    """Measure the true error of IK solutions on learned models (robot FK as the oracle)."""
    rng = np.random.default_rng(4)
    T_goal = paper8.fk(paper8.random_configurations(goals, rng))
    out = {}
    for learner, grid in (('psom', 5), ('trig', 3)):
        model = make_decomposition(learner, paper8.joint_names, paper8.lower, paper8.upper,
                                   grid)
        report = train_offline(model, SimulatedArm(paper8), recipe_rng(0))
        start = time.perf_counter()
        results = [solve_ik(model, T, paper8.lower, paper8.upper, restarts=8,
                            rng=np.random.default_rng(i)) for i, T in enumerate(T_goal)]
        seconds = (time.perf_counter() - start) / goals
        q = np.array([r.q for r in results])
        pos, rot = pose_errors(paper8.fk(q), T_goal)
        res = np.array([r.position_residual_m for r in results]) * 1000.0
        out[learner] = (grid, report.samples, pos.mean(), np.quantile(pos, 0.95), rot.mean(),
                        res.mean(), np.mean([r.converged for r in results]), seconds)
    return out


def dh_vs_model_free(paper8):
    """Accuracy vs samples on truths inside and outside the DH model class."""
    perturbed = _perturbed(paper8)
    truths = {
        'DH offsets + tool (clean)': perturbed,
        'bent tool (20 deg about tool z)': DeformedRobot(
            perturbed, tool_rotation=[0.0, 0.0, np.radians(20.0)]),
        'joint coupling (j3 += 0.05 j2)': DeformedRobot(perturbed, coupling=[(2, 1, 0.05)]),
    }
    rows = []
    for name, truth in truths.items():
        for g in (3, 4, 5, 6):
            row = [name, g]
            for learner in ('dh', 'trig', 'psom'):
                r = fit_experiment(paper8, learner, grid=str(g), chains=2, truth=truth,
                                   test_size=500, seed=0)
                row.append(_fmt(r['mean_mm']))
            row.insert(2, r['samples'])
            rows.append(row)
    return rows


def _mlp():
    """Return the MLP peer: inputs and outputs standardised, (128, 128) ReLU, Adam."""
    network = MLPRegressor(hidden_layer_sizes=(128, 128), max_iter=2000, tol=1e-7,
                           n_iter_no_change=20, random_state=0)
    return TransformedTargetRegressor(make_pipeline(StandardScaler(), network),
                                      transformer=StandardScaler())


def _gp(n: int):
    """Return the GP peer: an ARD RBF kernel (one length scale per joint), fitted by ML-II."""
    kernel = ConstantKernel(1.0) * RBF(length_scale=np.ones(n), length_scale_bounds=(1e-2, 1e3))
    return GaussianProcessRegressor(kernel, alpha=1e-8, normalize_y=True,
                                    n_restarts_optimizer=1, random_state=0)


def peers(paper8):
    """
    Position error of the peers and of ours on paper8: mean mm on the 1000-point test set.

    Peers and trig get the same uniform random configurations (trig fitted from scratch,
    core/trig_from_motion.py); the PSOM column is ours on its own grid of that size.
    """
    q_test, T_test = evaluation_set(paper8, paper8, 1000, 0)
    rows = []
    for m in PEER_SAMPLES:
        q = paper8.random_configurations(m, np.random.default_rng(11))
        T = paper8.fk(q)
        row = [m]
        for make in (_mlp, lambda: _gp(paper8.n)):
            if make is not _mlp and m > GP_SAMPLES:
                row.append('-')
                continue
            start = time.perf_counter()
            model = make().fit(q, T[:, :3, 3])
            error = np.linalg.norm(model.predict(q_test) - T_test[:, :3, 3], axis=1) * 1000.0
            row.append(f'{_fmt(error.mean())} ({time.perf_counter() - start:.0f} s)')
        trig = make_decomposition('trig', paper8.joint_names, paper8.lower, paper8.upper, 3)
        fit_trig_from_motion(trig, q, T)
        row.append(_fmt(evaluate(trig, q_test, T_test)['mean_mm']))
        grid = PSOM_GRIDS.get(m)
        row.append('-' if grid is None else
                   _fmt(fit_experiment(paper8, 'psom', grid=str(grid), seed=0)['mean_mm']))
        rows.append(row)
    return rows


def main(argv=None) -> int:
    """Run everything and print (and with --write, store) the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--write', action='store_true', help=f'update {DOC}')
    args = parser.parse_args(argv)
    paper5, paper8 = load_robot('paper5'), load_robot('paper8')
    started = time.perf_counter()
    to_mm = samples_to_one_mm(paper8)
    few = dh_random(paper8)
    noisy, best_noisy = noise_errors(paper8)
    adapt = adaptation(paper5)
    query, update = timings(paper5, paper8)
    ik = ik_errors(paper8)
    rows = dh_vs_model_free(paper8)
    peer_rows = peers(paper8)

    needs = {'psom': 'no (joint ranges)', 'gmm': 'no (joint ranges)',
             'trig': 'no (joint ranges; joints revolute)', 'dh': 'yes (nominal DH + tool)'}
    main_rows = []
    for learner in LEARNERS:
        samples, mean, g = to_mm[learner]
        reach = (f'{samples} (grid {g}, {_fmt(mean)} mm)' if mean <= 1.0 else
                 f'> {samples} ({_fmt(mean)} mm at grid {g})')
        n_samples, n_mean = noisy[learner]
        noise_cell = f'{_fmt(n_mean)} mm ({n_samples})'
        cells = []
        for deformation, mode in DEFORMATIONS:
            if learner == 'gmm':
                cells.append('n/a (offline only)')
            elif learner == 'dh':
                a20, a100 = adapt['dh', deformation]
                cells.append(f'refit: {_fmt(a20)} mm @20, {_fmt(a100)} mm @100')
            else:
                e250, e1000 = adapt[learner, deformation]
                cells.append(f'{_fmt(e250)} mm @250, {_fmt(e1000)} mm @1000')
        upd = (f'{update[learner] * 1e6:.0f} us/sample' if learner in ('psom', 'trig') else
               (f'refit {update["dh"]:.2f} s (100 samples)' if learner == 'dh' else 'n/a'))
        main_rows.append([learner, reach, noise_cell, *cells,
                          f'{query[learner] * 1e6:.1f} us', upd, needs[learner]])
    parts = [
        '### All learners (paper8 with DH offsets + tool, 2 chains, offline; paper5 online)',
        _table(['learner', 'samples to 1 mm (paper8)', 'noise 1 mm / 0.5 deg, mean (samples)',
                'online after tool 0.4 m (n2_only)', 'online after encoders +10 deg '
                '(concurrent)', 'query time', 'update time', 'needs a model?'], main_rows),
        f'trig, noise, best split of the 2000-sample budget (grid 6,6,6,6,5,5,5,5, '
        f'equidistant): {_fmt(best_noisy[1])} mm mean from {best_noisy[0]} samples.',
        'dh from random configurations instead of the sweeps (same perturbed truth): '
        + ', '.join(f'{m} samples {_fmt(e)} mm' for m, e in few) + '.',
        '### IK on learned models (paper8, 200 random reachable goals, true error by the '
        'robot FK)',
        _table(['model', 'offline samples', 'true mean mm', 'true q95 mm', 'true mean deg',
                'model residual mean mm', 'converged', 'time per goal'],
               [[f'{k} grid {v[0]}', v[1], _fmt(v[2]), _fmt(v[3]), _fmt(v[4]), _fmt(v[5]),
                 f'{v[6]:.0%}', f'{v[7] * 1000:.0f} ms'] for k, v in ik.items()]),
        '### DH calibration vs model-free learners (paper8, same sweep samples, mean mm)',
        _table(['truth', 'grid', 'samples', 'dh', 'trig', 'psom'], rows),
        '### Peers: scikit-learn GP (ARD RBF) and MLP (128, 128) (paper8, position mean mm, '
        'fit time in brackets)',
        _table(['samples', 'MLP (128, 128), uniform samples', 'GP (ARD RBF), uniform samples',
                'trig, 2 chains, same uniform samples', 'psom, 2 chains, its grid'],
               peer_rows),
        f'_Generated by `benchmarks/learners.py` in {time.perf_counter() - started:.0f} s._',
    ]
    text = '\n\n'.join(parts)
    print(text)
    if args.write:
        doc = DOC.read_text()
        if BEGIN not in doc or END not in doc:
            print(f'{DOC}: markers {BEGIN} / {END} missing', file=sys.stderr)
            return 2
        head, rest = doc.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        DOC.write_text(f'{head}{BEGIN}\n{text}\n{END}{tail}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
