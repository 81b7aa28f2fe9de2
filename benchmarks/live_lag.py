"""
The learner node's path through online learning: pairs with the joints' velocity and stamp.

A learner node with the time offset given hands `OnlineLearner.learn` each pair with the
joints' velocity at its joint state and the pose's stamp (calibration/session.py); the
experiments (`kdecomp adapt`) give stamps alone.  This runs the node's path on an intact
robot: trig grid 3 trained offline, then a trajectory (a new random target every 1.5 s,
1 rad/s, 117 Hz) whose poses are paired with the joint states `--stamps` ms earlier (< 0:
later), the velocity by central differences of the paired states, optionally with pose
noise.  Printed per robot and stamp error: the lag the learner estimated (ms, the truth is
the stamp error) and the final test-set mean position error (mm, 500 uniform
configurations).  `--without-stamp` gives the velocity alone (the node before stop 28).
Not a test.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/live_lag.py [--robots paper5 ur5]
        [--stamps 4 -4] [--samples 4000] [--noise] [--without-stamp]
"""

import argparse
import sys

from kdecomp_ros.core.arm import add_pose_noise, SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.online import OnlineLearner
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.experiments.motion import Motion, motion_stream
import numpy as np


def run(robot_name: str, stamp_ms: float, samples: int, noise: bool, stamped: bool) -> tuple:
    """Return (the estimated lag in ms, the final mean position error in mm)."""
    robot = load_robot(robot_name)
    decomp = make_decomposition('trig', robot.joint_names, robot.lower, robot.upper, '3')
    fit_offline(decomp, SimulatedArm(robot))
    motion = Motion('trajectory', stamp_error_ms=stamp_ms)
    rng = np.random.default_rng(0)
    paired, observed = motion_stream(motion, robot, samples, rng)
    stamps = motion.stamps(samples)
    velocity = np.gradient(paired, stamps, axis=0)
    T = robot.fk(observed)
    if noise:
        T = add_pose_noise(T, 0.2e-3, np.radians(0.05), rng)
    online = OnlineLearner(decomp)
    for k in range(samples):
        online.learn(paired[k], T[k], 'concurrent', stamp=stamps[k] if stamped else None,
                     velocity=velocity[k])
    q = robot.random_configurations(500, np.random.default_rng(1))
    error = np.linalg.norm(decomp.predict(q)[:, :3, 3] - robot.fk(q)[:, :3, 3], axis=1)
    lag = online.residual_lag
    return (float('nan') if lag is None else lag * 1e3), float(np.mean(error)) * 1e3


def main(argv=None) -> int:
    """Print one Markdown row per robot and stamp error."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--robots', nargs='+', default=['paper5', 'ur5', 'paper8'])
    parser.add_argument('--stamps', nargs='+', type=float, default=[4.0, -4.0])
    parser.add_argument('--samples', type=int, default=4000)
    parser.add_argument('--noise', action='store_true', help='0.2 mm / 0.05 deg pose noise')
    parser.add_argument('--without-stamp', action='store_true',
                        help="the joints' velocity alone, no stamp")
    args = parser.parse_args(argv)
    if args.samples < 2:
        parser.error('--samples must be at least 2')
    print(f'## The live path, trig intact, {args.samples} samples, '
          f'{"0.2 mm / 0.05 deg noise" if args.noise else "noise-free"}, '
          f'{"velocity alone" if args.without_stamp else "velocity and stamp"}')
    print('| robot | stamp error ms | lag ms | final mean mm |')
    print('|---|---:|---:|---:|')
    for robot in args.robots:
        for stamp_ms in args.stamps:
            lag, mean = run(robot, stamp_ms, args.samples, args.noise, not args.without_stamp)
            print(f'| {robot} | {stamp_ms:g} | {lag:.3f} | {mean:.4f} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
