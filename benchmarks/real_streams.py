"""
The offline phase on a real set-up's streams: model error and time per target.

Usage: .venv/bin/python benchmarks/real_streams.py [--learner psom] [--grid 5]
       [--robot puma560] [--half-range 0.6] [--joint-speed 1.5] [--noise 0.0002]

The outside driver and tracker of kdecomp_ros/graph/outside_rig.py (joint_states 500 Hz with
a gripper joint in the driver's own name order, a best-effort tracker at 120 Hz stamped on
arrival 8 ms after capture, 3 % of frames lost, `--noise` m per axis), a learner told none of
that timing, and an evaluator on a test set of the workspace (+-`--half-range` rad around the
middle of every joint range).  Runs `learner/start_offline_phase` (commanded by
joint_trajectory), then prints the phase's answer (samples, seconds, time per target and
after the joints reached it) and the test-set error.  Issue "Real robot streams": PSOM grid 5
on a 6-DoF arm < 2 mm mean.  Nothing here is asserted; timings depend on the machine's load.
"""

import argparse
from pathlib import Path
import sys
import tempfile

from kdecomp_ros import contract
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.graph.client import GraphClient
from kdecomp_ros.graph.processes import allocate_domain_id, ProcessGroup
from kdecomp_ros.ros.diagnostics import values_of


def main() -> int:
    """Run the offline phase once and print what it measured."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--learner', default='psom')
    parser.add_argument('--grid', type=int, default=5)
    parser.add_argument('--robot', default='puma560')
    parser.add_argument('--half-range', type=float, default=0.6)
    parser.add_argument('--joint-speed', type=float, default=1.5)
    parser.add_argument('--noise', type=float, default=0.0002)
    args = parser.parse_args()
    robot = load_robot(args.robot)
    middle = (robot.lower + robot.upper) / 2
    # No sim_arm to publish the robot: the learner and evaluator get its description.
    joints = {'robot_description': robot.description, 'joint_names': robot.joint_names,
              'joint_lower': (middle - args.half_range).tolist(),
              'joint_upper': (middle + args.half_range).tolist()}
    with tempfile.TemporaryDirectory() as tmp, ProcessGroup(allocate_domain_id(),
                                                            Path(tmp)) as group:
        group.start('outside_rig', {'robot': args.robot, 'tracker_stamp': 'receive',
                                    'joint_speed': args.joint_speed,
                                    'position_noise_std': args.noise},
                    module='kdecomp_ros.graph.outside_rig')
        group.start('learner', {**joints, 'learner_type': args.learner, 'grid': [args.grid],
                                'mode': 'frozen', 'command_type': 'joint_trajectory',
                                'command_speed': args.joint_speed, 'settle_timeout': 10.0})
        group.start('evaluator', {**joints, 'period': 2.0, 'test_size': 500})
        client = GraphClient(group.domain_id)
        try:
            client.wait_for_node('/learner')
            ok, message = client.trigger('/learner/start_offline_phase', timeout=3600)
            print(f'{args.robot} {args.learner} grid {args.grid}: offline phase '
                  f'{"done" if ok else "FAILED"}: {message}')
            if not ok:
                return 1
            status = client.wait_for_status(contract.TEST_SET_STATUS,
                                            lambda s: s.level != s.STALE, timeout=60)
            values = values_of(status)
            print(f'test set: mean {float(values["mean_mm"]):.3f} mm, max '
                  f'{float(values["max_mm"]):.3f} mm, mean {float(values["mean_deg"]):.4f} deg')
        finally:
            client.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
