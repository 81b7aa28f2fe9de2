"""
What the samples of a trajectory allow one learning chain, against i.i.d. samples.

Usage: .venv/bin/python benchmarks/trajectory_bound.py [--samples 10000]
       [--robots paper5 ur5 puma560 paper8] [--learners trig [psom]]
       [--deformation tool:0.1] [--mode n2_only]

For each robot and learner, the setting of `kdecomp adapt` (offline model of the intact
robot, 0.2 mm / 0.05 deg pose noise on the deformed robot's stream, no stamp error) is
built for both motions, and the one learning chain is fitted to all the samples at once:
the posterior mean under the online learner's own prior (core.online, P0 after a shift:
the plain prior, and a PSOM chain's revolute prior) and noise (noise_std), every sample
weighted alike, as the pose noise is.  That is what a Kalman filter without forgetting and
without the moving-sample weights ends at.  For the trig learner, whose model of a
revolute chain is exact and whose prior is weak against thousands of samples, it is the
least-squares fit, and no unbiased estimator does better on these samples (Gauss-Markov):
the ratio is what a trajectory costs whatever learns from it, against the issue's "within
2x the i.i.d. figure".  A PSOM fit on a trajectory depends on its regularisation (the
online learner's moving-sample weights add some), so its rows are no such bound.  The
row gives the test-set mean (mm) of both fits and their ratio.  Seeded; nothing is
asserted.
"""

import argparse
import sys

from kdecomp_ros.core.learner import flatten_poses
from kdecomp_ros.core.online import OnlineLearner
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import chain_targets, learning_chains
from kdecomp_ros.experiments.fit_adapt import evaluate, online_setting
from kdecomp_ros.experiments.motion import Motion
import numpy as np
from online_motion import GRID, NOISE


def posterior_fit(robot, learner: str, deformation: str, mode: str, samples: int,
                  motion: str) -> float:
    """Fit the learning chain to the whole stream at once; return the test-set mean (mm)."""
    setting = online_setting(robot, deformation, samples, grid=GRID[learner],
                             learner=learner, test_size=500, motion=Motion(motion), **NOISE)
    model = setting.model
    online = OnlineLearner(model)
    (j,) = learning_chains(mode, model.d)
    chain = model.chains[j]
    P0 = online.prior_covariance(j)
    outputs = model.chain_outputs(setting.stream)
    H = chain.design(setting.stream[:, model.slices[j]])
    Y = np.array([flatten_poses(chain_targets(model, q, T, [o[i] for o in outputs])[j])
                  for i, (q, T) in enumerate(zip(setting.stream, setting.poses))])
    shape = chain.weights.shape
    W0 = chain.weights.reshape(len(P0), 12)
    information = H.T @ H + online.noise_std ** 2 * np.linalg.inv(P0)
    chain.weights = (W0 + np.linalg.solve(information, H.T @ (Y - H @ W0))).reshape(shape)
    return evaluate(model, setting.q_test, setting.T_test)['mean_mm']


def main(argv=None) -> int:
    """Print one Markdown row per robot and learner."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--samples', type=int, default=10000)
    parser.add_argument('--robots', nargs='+', default=['paper5', 'ur5', 'puma560', 'paper8'])
    parser.add_argument('--learners', nargs='+', choices=sorted(GRID), default=['trig'])
    parser.add_argument('--deformation', default='tool:0.1')
    parser.add_argument('--mode', choices=('n2_only', 'n1_only'), default='n2_only')
    args = parser.parse_args(argv)
    if args.samples < 1:
        parser.error('--samples must be >= 1')
    print(f'{args.samples} samples, {args.deformation}, {args.mode}, 0.2 mm / 0.05 deg noise: '
          f'the learning chain fitted to all of them at once, test-set mean in mm')
    print('| robot | learner | i.i.d. | trajectory | trajectory / i.i.d. |')
    print('|---|---|---:|---:|---:|')
    for name in args.robots:
        robot = load_robot(name)
        for learner in args.learners:
            iid, trajectory = (posterior_fit(robot, learner, args.deformation, args.mode,
                                             args.samples, motion)
                               for motion in ('random', 'trajectory'))
            print(f'| {name} | {learner} | {iid:.3g} | {trajectory:.3g} | '
                  f'{trajectory / iid:.2f} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
