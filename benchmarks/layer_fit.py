"""
The deformation layer fitted to a whole stream at once: with every direction, or the free.

Usage: .venv/bin/python benchmarks/layer_fit.py [--samples 10000] [--robots ur5 puma560]
       [--psom-grid 8] [--motion trajectory random] [--iterations 6]

For each robot and motion, the setting of `kdecomp adapt` (the PSOM's offline model of the
intact robot, 0.2 mm / 0.05 deg pose noise on the stream of the robot with every encoder
+5 deg, no stamp error) is built, and the layer's numbers of both chains (core.
deformation_layer: the twists at the chain ends, the joints' offsets) are fitted to all
its samples by Gauss-Newton steps (core.layer_refit, the online learner's prior and noise),
once in every direction and once in its free directions only (DeformationLayer.
free_directions).  Printed per row: the test-set mean (mm) after each step of both fits,
and that of the offline model with the true offsets baked in, which no fit of the layer
should need to beat.  Per robot first: the smallest singular values of the layer's
Jacobian at the learner's 64 configurations (gauge_configurations), as shares of the largest
(free_directions leaves out those below 1e-2).  Seeded; nothing is asserted
(test/test_deformation_layer.py runs the online learner on such a stream).
"""

import argparse
import sys
from typing import List

from kdecomp_ros.core.deformation_layer import gauge_configurations
from kdecomp_ros.core.joint_refit import run_steps
from kdecomp_ros.core.layer_refit import layer_refit_steps
from kdecomp_ros.core.online import OnlineLearner, pose_noise
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.experiments.fit_adapt import evaluate, online_setting
from kdecomp_ros.experiments.motion import Motion
import numpy as np
from online_motion import NOISE

SHIFT_DEG = 5.0


def fit(robot, grid: str, motion: str, samples: int, iterations: int,
        free: bool) -> List[float]:
    """Fit the layer to the whole stream; return the test-set mean (mm) after each step."""
    setting = online_setting(robot, f'encoder:{SHIFT_DEG:g}', samples, grid=grid,
                             test_size=500, motion=Motion(motion), **NOISE)
    model, chains = setting.model, [0, 1]
    online = OnlineLearner(model)
    index = online.layer.parameters(chains)
    q, T = np.asarray(setting.stream), np.asarray(setting.poses)
    directions = (online.layer.free_directions(model, chains, gauge_configurations(model))
                  if free else np.eye(len(index)))
    noise = pose_noise(online.noise_std, online.noise_orientation_std)
    precision = np.outer(np.ones(len(q)), 1.0 / noise) / online.noise_std ** 2
    errors = []
    for _ in range(iterations):
        normals = run_steps(layer_refit_steps(model, online.layer, q, T, precision,
                                              np.zeros_like(q), index, 0.0, False,
                                              online.layer.prior[index]))
        # Baked into the chains as the learner bakes its layer's steps.
        online._step_layer(normals.step(directions), 0.0, index, chains)
        errors.append(evaluate(model, setting.q_test, setting.T_test)['mean_mm'])
    return errors


def smallest_values(robot, grid: str, count: int = 6) -> np.ndarray:
    """Return the layer's `count` smallest singular values (of both chains), as shares."""
    model = online_setting(robot, 'none', 1, grid=grid, test_size=1).model
    share, _ = OnlineLearner(model).layer.spectrum(model, [0, 1], gauge_configurations(model))
    return share[-count:]


def true_offsets(robot, grid: str) -> float:
    """Return the test-set mean (mm) of the offline model with the true offsets baked in."""
    setting = online_setting(robot, f'encoder:{SHIFT_DEG:g}', 1, grid=grid, test_size=500,
                             **NOISE)
    for chain in setting.model.chains:
        chain.weights = chain.shifted_weights(np.full(len(chain.grid), np.radians(SHIFT_DEG)))
    return evaluate(setting.model, setting.q_test, setting.T_test)['mean_mm']


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--samples', type=int, default=10000)
    parser.add_argument('--robots', nargs='+', default=['ur5'])
    parser.add_argument('--psom-grid', default='8')
    parser.add_argument('--motion', nargs='+', default=['trajectory', 'random'],
                        choices=('trajectory', 'random'))
    parser.add_argument('--iterations', type=int, default=6)
    args = parser.parse_args(argv)
    print(f'{args.samples} samples, encoders +{SHIFT_DEG:g} deg, PSOM grid {args.psom_grid}, '
          'test-set mean in mm after each Gauss-Newton step')
    print('| robot | motion | every direction | free directions | true offsets |')
    print('|---|---|---|---|---|')
    for name in args.robots:
        robot = load_robot(name)
        shares = ', '.join(f'{v:.2g}' for v in smallest_values(robot, args.psom_grid))
        print(f'| {name} | the 6 smallest singular values, shares of the largest: {shares} '
              '| | | |')
        best = true_offsets(robot, args.psom_grid)
        for motion in args.motion:
            every, free = (' / '.join(f'{e:.3g}' for e in fit(
                robot, args.psom_grid, motion, args.samples, args.iterations, f))
                for f in (False, True))
            print(f'| {name} | {motion} | {every} | {free} | {best:.3g} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
