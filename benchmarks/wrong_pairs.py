"""
A burst of wrong pairs in the online stream: undone by the shift probation, or not.

Usage: .venv/bin/python benchmarks/wrong_pairs.py [--samples 2000] [--burst 20]
       [--at 1000] [--seed 8] [--tool 0.0]

paper5, trained offline (PSOM grid 5, trig grid 3), then `--samples` trajectory samples of
the intact robot (a new random target every 1.5 s, 1 rad/s per joint, 117 Hz, 0.2 mm /
0.05 deg pose noise) through `OnlineLearner.learn`.  From sample `--at`, `--burst` samples
carry the joints of a stray joint_states source (the middle of the ranges + 0.3 rad) with
the true poses: what a second publisher or a tracker swapping markers feeds the learner.
With `--tool` L the poses are of the robot with a tool of L m: the fresh model's first
samples are then a shift, and a burst before sample 3,000 falls inside its anchor period
(`--samples 3000 --at 1500 --tool 0.1`).
Printed per learner and mode: the mean test-set error (500 random configurations, mm) at
the end without the burst, with it, and with it but no probation (`probation=0`), and the
shifts declared and reverted.  Seeded; nothing is asserted
(test/test_online_motion.py::test_a_run_of_wrong_pairs_is_undone_after_the_shift_probation).
"""

import argparse
import sys

from kdecomp_ros.core.arm import add_pose_noise, SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.metrics import pose_errors
from kdecomp_ros.core.online import OnlineLearner
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.experiments.motion import Motion, motion_stream
import numpy as np

GRID = {'psom': '5', 'trig': '3'}
CASES = (('psom', 'n2_only'), ('psom', 'concurrent'), ('trig', 'n2_only'),
         ('trig', 'concurrent'))


def run(robot, learner: str, mode: str, stream, burst: range, **options):
    """Learn the stream with the burst's joints replaced; return (end error mm, counters)."""
    q, T, test, truth = stream
    decomp = make_decomposition(learner, robot.joint_names, robot.lower, robot.upper,
                                GRID[learner])
    fit_offline(decomp, SimulatedArm(robot))
    online = OnlineLearner(decomp, **options)
    stray = (robot.lower + robot.upper) / 2 + 0.3
    for i, (qi, Ti) in enumerate(zip(q, T)):
        online.learn(stray if i in burst else qi, Ti, mode)
    return float(pose_errors(decomp.predict(test), truth)[0].mean()), online.counters


def main(argv=None) -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--samples', type=int, default=2000)
    parser.add_argument('--burst', type=int, default=20)
    parser.add_argument('--at', type=int, default=1000)
    parser.add_argument('--seed', type=int, default=8)
    parser.add_argument('--tool', type=float, default=0.0)
    args = parser.parse_args(argv)
    robot = load_robot('paper5')
    rng = np.random.default_rng(args.seed)
    q, _ = motion_stream(Motion('trajectory'), robot, args.samples, rng)
    poser = robot.with_tool([args.tool, 0.0, 0.0])
    T = add_pose_noise(poser.fk(q), 0.0002, np.radians(0.05), rng)
    test = robot.random_configurations(500, np.random.default_rng(9))
    stream = (q, T, test, poser.fk(test))
    burst = range(args.at, args.at + args.burst)
    print(f'paper5, {args.samples} trajectory samples, {args.burst} stray pairs from sample '
          f'{args.at}, seed {args.seed}, tool {args.tool} m; end error, mm')
    print('| learner | mode | no burst | burst | burst, probation 0 | shifts / reverted |')
    print('|---|---|---|---|---|---|')
    for learner, mode in CASES:
        control, _ = run(robot, learner, mode, stream, range(0))
        error, counters = run(robot, learner, mode, stream, burst)
        unguarded, _ = run(robot, learner, mode, stream, burst, probation=0)
        print(f'| {learner} | {mode} | {control:.3f} | {error:.3f} | {unguarded:.1f} | '
              f'{counters["shifts"]} / {counters["shifts_reverted"]} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
