"""
CPU of one evaluator round on its node's thread: through message objects and as CDR bytes.

Each `period` the evaluator sends its test set (paper5, 1000 configurations by default) to
the model and to the ground truth and reads their two answers.  Printed per step, best of
`--rounds` (ms): the message path it took before (a JointTrajectory of 1000 points built,
serialised for each publisher; each PoseArray answer deserialised into 1000 Pose objects
and converted) and the bytes path it takes now (ros/fk_cdr.py: the query serialised once and
restamped, the answers read as N x 7 doubles).  Not a test.

    .venv/bin/python benchmarks/evaluator_cost.py [--size 1000] [--rounds 20]
"""

import argparse
import sys
import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseArray
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.ros.conversions import matrices_from_pose_values, matrices_from_poses
from kdecomp_ros.ros.fk_cdr import FkCdr, restamped
from kdecomp_ros.ros.fk_query import answer_msg, query_msg
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message


def best_ms(step, rounds: int) -> float:
    """Return the shortest of `rounds` calls of step(), ms."""
    best = float('inf')
    for _ in range(rounds):
        start = time.perf_counter()
        step()
        best = min(best, time.perf_counter() - start)
    return best * 1e3


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--size', type=int, default=1000, help='test configurations')
    parser.add_argument('--rounds', type=int, default=20)
    args = parser.parse_args()
    robot = load_robot('paper5')
    q = robot.random_configurations(args.size, np.random.default_rng(0))
    stamp = Time(sec=1_700_000_000, nanosec=5)
    query = query_msg(robot.joint_names, q, stamp)
    answer = serialize_message(answer_msg(query, robot.fk(q), 'world'))
    template = serialize_message(query)
    cdr = FkCdr('')
    if not cdr.verified:
        print('FkCdr is not verified against this rclpy: the evaluator takes the message path',
              file=sys.stderr)
        return 1
    rows = [
        ('query: build the message', lambda: query_msg(robot.joint_names, q, stamp),
         lambda: None),
        ('query: serialise it (per publisher)', lambda: serialize_message(query),
         lambda: restamped(template, (stamp.sec, stamp.nanosec))),
        ('answer: deserialise (per answer)', lambda: deserialize_message(answer, PoseArray),
         lambda: cdr.read_answer(answer)),
    ]
    poses = deserialize_message(answer, PoseArray).poses
    _, positions, quaternions = cdr.read_answer(answer)
    rows.append(('answer: to (N, 4, 4) (per answer)', lambda: matrices_from_poses(poses),
                 lambda: matrices_from_pose_values(positions, quaternions)))
    print(f'## One evaluator round, paper5, {args.size} configurations, best of '
          f'{args.rounds} (ms)')
    print('| step | messages | bytes |')
    print('|---|---:|---:|')
    totals = [0.0, 0.0]
    for name, old, new in rows:
        times = [best_ms(old, args.rounds), best_ms(new, args.rounds)]
        # Two publishers and two answers a round (model and ground truth).
        count = 1 if name.startswith('query: build') else 2
        totals = [t + count * x for t, x in zip(totals, times)]
        print(f'| {name} | {times[0]:.3f} | {times[1]:.3f} |')
    print(f'| a round (two queries sent, two answers read) | {totals[0]:.2f} | {totals[1]:.2f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
