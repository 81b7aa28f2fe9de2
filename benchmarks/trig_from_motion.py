"""
Trig from scratch from trajectory motion: accuracy on a uniform test set (docs/LEARNERS.md).

Usage: .venv/bin/python benchmarks/trig_from_motion.py [--robots paper8 ur5 ...]
       [--pairs 2000] [--seconds 180] [--seeds 1 2 3] [--chains 2]

For each robot and seed: `pairs` (q, pose) pairs taken evenly over `seconds` of trajectory
motion (experiments/motion.py: a new random target every 1.5 s, 1 rad/s per joint), poses
exact and with 1 mm / 0.5 deg noise per axis, fitted by core/trig_from_motion.py; the mean
position error on 1000 uniform random configurations (seed 0).  Prints a Markdown table.
"""

import argparse
import sys
import time

from kdecomp_ros.core.arm import add_pose_noise
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.trig_from_motion import fit_trig_from_motion
from kdecomp_ros.experiments.fit_adapt import evaluate, evaluation_set
from kdecomp_ros.experiments.motion import Motion, motion_stream
import numpy as np

NOISE = ((0.0, 0.0), (1e-3, np.radians(0.5)))     # (m, rad) per axis


def trajectory_pairs(robot, count: int, seconds: float, seed: int):
    """Return `count` configurations taken evenly over `seconds` of trajectory motion."""
    motion = Motion(kind='trajectory')
    total = int(seconds * motion.sample_hz)
    _, q = motion_stream(motion, robot, total, np.random.default_rng(seed))
    return q[np.linspace(0, total - 1, count).round().astype(int)]


def main(argv=None) -> int:
    """Run every robot and seed, print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--robots', nargs='+', default=['paper8'])
    parser.add_argument('--pairs', type=int, default=2000)
    parser.add_argument('--seconds', type=float, default=180.0)
    parser.add_argument('--seeds', type=int, nargs='+', default=[1])
    parser.add_argument('--chains', type=int, default=2)
    args = parser.parse_args(argv)
    print('| robot | chains | pairs | motion s | seed | noise | ALS passes | mean mm | fit s |')
    print('|---|---|---|---|---|---|---|---|---|')
    for name in args.robots:
        robot = load_robot(name)
        q_test, T_test = evaluation_set(robot, robot, 1000, 0)
        for seed in args.seeds:
            q = trajectory_pairs(robot, args.pairs, args.seconds, seed)
            for position_std, orientation_std in NOISE:
                T = add_pose_noise(robot.fk(q), position_std, orientation_std,
                                   np.random.default_rng(seed + 100))
                model = make_decomposition('trig', robot.joint_names, robot.lower,
                                           robot.upper, 3, chains=args.chains)
                start = time.perf_counter()
                passes, _ = fit_trig_from_motion(model, q, T)
                seconds = time.perf_counter() - start
                mean = evaluate(model, q_test, T_test)['mean_mm']
                noise = 'none' if position_std == 0 else '1 mm / 0.5 deg'
                print(f'| {name} | {args.chains} | {args.pairs} | {args.seconds:g} | {seed} | '
                      f'{noise} | {passes} | {mean:.3g} | {seconds:.1f} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
