"""
What a refit over all the online samples at once can reach: the floor of concurrent learning.

The online learner refits its chains to a memory of at most 500 samples every 50 pairs.
This runs the same refit (a joint Gauss-Newton step, then an alternating least-squares
pass, core.joint_refit) over every sample of the stream at once, from the offline model
and towards it, until it has converged (8 rounds), and prints the test-set mean error
after each round.  No online learner can do better from these samples with this prior, so
the floor tells a target the data cannot reach from one the learner misses.

`--robot` (paper5), encoders +5 deg, 0.2 mm / 0.05 deg pose noise, the stream of `kdecomp adapt`
(seed 0), its joint states `--stamp-error-ms` off.  The pull towards the offline model
is `--ridge` E|h|^2 on every weight plus, for PSOM chains, `--smoothness` times their
curvature (PSOM.roughness, scaled to that trace), as core.online pulls; then the error by
the test points' distance from the samples.  Not a test: nothing is asserted.

    .venv/bin/python benchmarks/refit_floor.py [--robot paper5] [--learner psom]
        [--motion trajectory] [--samples 10000] [--ridge 1e-2] [--smoothness 0 100]
        [--stamp-error-ms 0]
"""

import argparse

from kdecomp_ros.core.arm import add_pose_noise, SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.joint_refit import gauss_newton_refit, refit_chains
from kdecomp_ros.core.online import curvature_pull
from kdecomp_ros.core.recipes import recipe_rng, train_offline
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.experiments.fit_adapt import evaluate, evaluation_set, parse_deformation
from kdecomp_ros.experiments.motion import Motion, motion_stream
import numpy as np
from scipy.spatial import cKDTree

GRID = {'psom': '5', 'trig': '3'}
ROUNDS = 8


def pulls(decomp, ridge: float, smoothness: float) -> list:
    """Return each chain's pull: ridge E|h|^2 I, plus its curvature pull (core.online)."""
    out = []
    for chain in decomp.chains:
        H = chain.design(chain.training_inputs())
        diagonal = np.full(H.shape[1], ridge * float(np.mean(np.sum(H ** 2, axis=1))))
        curvature = curvature_pull(chain, diagonal, smoothness)
        out.append(diagonal if curvature is None else np.diag(diagonal) + curvature)
    return out


def floor(robot, learner: str, motion: str, samples: int, ridge: float, smoothness: float,
          stamp_ms: float = 0.0, seed: int = 0) -> list:
    """Return the test-set mean error (mm) before and after each round of batch refits."""
    deformed = parse_deformation('encoder:5')(robot)
    q_test, T_test = evaluation_set(robot, deformed, 1000, seed)
    decomp = make_decomposition(learner, robot.joint_names, robot.lower, robot.upper,
                                GRID[learner])
    train_offline(decomp, SimulatedArm(robot), recipe_rng(seed))
    # The stream and its noise exactly as adapt_experiment draws them.
    q, observed = motion_stream(Motion(motion, stamp_error_ms=stamp_ms), robot, samples,
                                np.random.default_rng(seed + 1))
    T = add_pose_noise(deformed.fk(observed), 0.2e-3, np.radians(0.05),
                       np.random.default_rng(seed + 3))
    pull = pulls(decomp, ridge, smoothness)
    anchors = [c.weights.reshape(-1, 12).copy() for c in decomp.chains]
    errors = [evaluate(decomp, q_test, T_test)['mean_mm']]
    for _ in range(ROUNDS):
        gauss_newton_refit(decomp, q, T, [0, 1], pull, anchors)
        refit_chains(decomp, q, T, [0, 1], pull, 1, anchors)
        errors.append(evaluate(decomp, q_test, T_test)['mean_mm'])
    return errors, by_distance(decomp, q, q_test, T_test)


def by_distance(decomp, q: np.ndarray, q_test: np.ndarray, T_test: np.ndarray) -> list:
    """
    Return (farthest distance rad, mean mm) of each fifth of the test points.

    Sorted by their distance from the nearest stream sample in the base chain's joints:
    how the error grows where the arm has not been.
    """
    joints = decomp.slices[0]
    distance = cKDTree(q[:, joints]).query(q_test[:, joints])[0]
    error = 1000.0 * np.linalg.norm(decomp.predict(q_test)[:, :3, 3] - T_test[:, :3, 3],
                                    axis=1)
    return [(float(distance[part].max()), float(error[part].mean()))
            for part in np.array_split(np.argsort(distance), 5)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--robot', default='paper5')
    parser.add_argument('--learner', choices=sorted(GRID), default='psom')
    parser.add_argument('--motion', choices=('random', 'trajectory'), default='trajectory')
    parser.add_argument('--samples', type=int, default=10000)
    parser.add_argument('--ridge', type=float, nargs='+', default=[1e-2])
    parser.add_argument('--smoothness', type=float, nargs='+', default=[0.0, 100.0])
    parser.add_argument('--stamp-error-ms', type=float, nargs='+', default=[0.0])
    args = parser.parse_args()
    robot = load_robot(args.robot)
    print(f'{robot.name} {args.learner}, encoders +5 deg, {args.samples} {args.motion} samples at '
          f'once; test-set mean mm after each of {ROUNDS} rounds')
    print('| stamp ms | ridge | smoothness | start | ' +
          ' | '.join(str(k + 1) for k in range(ROUNDS)) + ' |')
    print('|---|---|---|' + '---:|' * (ROUNDS + 1))
    rows = []
    for stamp_ms in args.stamp_error_ms:
        for ridge in args.ridge:
            for smoothness in args.smoothness:
                errors, fifths = floor(robot, args.learner, args.motion, args.samples, ridge,
                                       smoothness, stamp_ms)
                setting = f'| {stamp_ms:+g} | {ridge:g} | {smoothness:g} | '
                rows.append(setting + ', '.join(f'<= {d:.2f}: {e:.3g}' for d, e in fifths) +
                            ' |')
                print(setting + ' | '.join(f'{e:.3g}' for e in errors) + ' |', flush=True)
    print('\nMean mm by fifths of the test set, sorted by the distance (rad) from the nearest '
          "sample in the base chain's joints")
    print('| stamp ms | ridge | smoothness | fifths |\n|---|---|---|---|\n' + '\n'.join(rows))


if __name__ == '__main__':
    main()
