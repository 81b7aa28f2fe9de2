"""
Where the learner's time per message goes: its per-message path taken apart, in us.

Builds the learner node in this process (real rclpy objects, a trained paper5 grid-5
model, mode concurrent) without spinning it, and times each step of its joint-state and
pose callbacks on the messages the driver load sends (benchmarks/driver_load.py): CDR
deserialisation (what the executor's take does), validation, the throttled logger's call
(rclpy inspects the caller's frame on every call, even when it prints nothing; the
learner now only counts, calibration.validation.Rejections), numpy on one-row arrays, the
prediction, building and publishing the answer, one learning step, and the whole
callbacks, one message at a time and as a drained batch of 10 (one answer).  Then the
executors' own cost per message: a no-op subscription on a loopback publisher, drained by
SingleThreadedExecutor.spin_once and by EventsExecutor.  Median of five rounds of
`--messages` calls.  Also writes a cProfile of the joint-state callback to --profile
(optional).

    .venv/bin/python benchmarks/message_path.py [--messages 3000] [--profile out.prof]
"""

import argparse
import cProfile
import os
from pathlib import Path
import sys
import tempfile
import time
from typing import Callable, List

from driver_load import trajectory
from geometry_msgs.msg import PoseStamped
from kdecomp_ros.calibration.validation import check_pose, check_range, InvalidMessage
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.model_io import save_model
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline, learn_sample
from kdecomp_ros.graph.processes import allocate_domain_id
from kdecomp_ros.nodes.learner import Learner
from kdecomp_ros.ros import qos
from kdecomp_ros.ros.conversions import pose_msgs_from_matrices, stamp_from_ns, stamp_ns
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

ROUNDS = 5              # of per_call_us


def per_call_us(fn: Callable[[int], object], count: int) -> float:
    """
    Return the time per call of fn(i), i = 0..count-1, in us: the median of five rounds.

    The median is less stretched by other processes on a shared machine than the mean.
    """
    rounds = []
    for _ in range(ROUNDS):
        start = time.perf_counter()
        for i in range(count):
            fn(i)
        rounds.append((time.perf_counter() - start) / count * 1e6)
    return float(np.median(rounds))


def _fresh(fn: Callable[[int], object]) -> Callable[[int], object]:
    """Return a function of i that calls fn(k) with k counting on across all rounds."""
    counter = iter(range(sys.maxsize))
    return lambda i: fn(next(counter))


def _messages(robot, count: int):
    """Return joint states and poses as the driver load sends them (1 kHz, poses 4 ms late)."""
    t = np.arange(count) / 1000.0
    q = trajectory(robot, t)
    base = time.time_ns()
    joints = []
    for i, row in enumerate(q.tolist()):
        msg = JointState(name=robot.joint_names, position=row)
        msg.header.stamp = stamp_from_ns(base + i * 1_000_000)
        joints.append(msg)
    poses = []
    for i, pose in enumerate(pose_msgs_from_matrices(robot.fk(q))):
        msg = PoseStamped(pose=pose)
        msg.header.frame_id = 'base'
        msg.header.stamp = stamp_from_ns(base + i * 1_000_000 + 370_000)
        poses.append(msg)
    return q, joints, poses


def _learner(model: Path) -> Learner:
    return Learner(parameter_overrides=[Parameter('model_path', value=str(model)),
                                        Parameter('mode', value='concurrent')])


def message_path(count: int, profile: str) -> List[tuple]:
    """Time the steps of the learner's callbacks; return (step, us per message) rows."""
    robot = load_robot('paper5')
    decomp = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, 5)
    fit_offline(decomp, SimulatedArm(robot))
    model = Path(tempfile.mkdtemp(prefix='kdecomp_path_')) / 'model.npz'
    save_model(model, decomp)
    node = _learner(model)
    q, joints, poses = _messages(robot, count)
    wire = [serialize_message(m) for m in joints]
    wire_pose = [serialize_message(m) for m in poses]
    T = robot.fk(q)
    session = node.session
    lower, upper = session.decomp.lower, session.decomp.upper
    margin = node.params['joint_range_margin']
    logger = node.get_logger()
    answer = session.fk(q[:1])
    refused = InvalidMessage('out_of_range', 'joint positions ...')
    rows = [
        ('deserialise JointState (CDR -> Python)',
         per_call_us(lambda i: deserialize_message(wire[i], JointState), count)),
        ('deserialise PoseStamped', per_call_us(
            lambda i: deserialize_message(wire_pose[i], PoseStamped), count)),
        ('validate joint state (names, range)', per_call_us(
            lambda i: check_range(node.joints.select(joints[i].name, joints[i].position),
                                  lower, upper, margin), count)),
        ('node clock now()', per_call_us(lambda i: node._now(), count)),
        ('throttled logger call (suppressed): no longer on the path', per_call_us(
            lambda i: logger.warning('x', throttle_duration_sec=1.0), count)),
        ('count a rejection (Rejections)', per_call_us(
            lambda i: node.rejections('joint_states', refused), count)),
        ('plain logger call below its level (debug)', per_call_us(
            lambda i: logger.debug('x'), count)),
        ('numpy: q[None], asarray, atleast_2d on one row', per_call_us(
            lambda i: np.atleast_2d(np.asarray(q[i][None], dtype=float)), count)),
        ('prediction: session.fk (1 configuration)', per_call_us(
            lambda i: session.fk(q[i][None]), count)),
        ('answer: matrix -> Pose msg -> PoseStamped', per_call_us(
            lambda i: PoseStamped(pose=pose_msgs_from_matrices(answer)[0]), count)),
        ('answer + publish predicted_pose (no subscriber)', per_call_us(
            lambda i: node._publish_prediction(i, answer), count)),
        ('validate pose (check_pose)', per_call_us(
            lambda i: check_pose(poses[i], 'base', 1e-3), count)),
        ('one learning step (learn_sample, concurrent)', per_call_us(
            lambda i: learn_sample(session.decomp, q[i], T[i], 'concurrent'), count // 3)),
    ]
    node.destroy_node()
    # Whole callbacks on a fresh node (the pairing state of the steps above is spent), each
    # round on new stamps (a repeated stamp would be refused, not predicted); the drain finds
    # nothing waiting (its one take_message is part of the figure).
    q, joints, poses = _messages(robot, ROUNDS * count)
    node = _learner(model)
    rows.append(('whole _on_joints (joint state callback)', per_call_us(
        _fresh(lambda k: node._on_joints(joints[k])), count)))
    node.destroy_node()
    node = _learner(model)
    batches = [[(stamp_ns(m.header.stamp), q[k]) for k, m in enumerate(joints[i:i + 10], i)]
               for i in range(0, ROUNDS * count, 10)]
    rows.append(('session.on_joint_states, drained batch of 10 (one answer), per joint state',
                 per_call_us(_fresh(lambda k: node.session.on_joint_states(
                     batches[k], node._now(), node._publish_prediction)), count // 10) / 10))
    node.destroy_node()
    node = _learner(model)
    rows.append(('whole _on_joints + _on_pose, 4 joint states per pose', per_call_us(
        _fresh(lambda k: (node._on_joints(joints[k]), k % 4 or node._on_pose(poses[k]))),
        count)))
    if profile:
        node.destroy_node()
        node = _learner(model)
        cProfile.runctx('for m in joints: node._on_joints(m)', globals(), {
            'node': node, 'joints': joints}, profile)
    node.destroy_node()
    return rows


def executor_cost(count: int) -> List[tuple]:
    """Return the executors' us per message of a no-op JointState subscription."""
    rows = []
    for label, make in (('SingleThreadedExecutor.spin_once', SingleThreadedExecutor),
                        ('EventsExecutor', EventsExecutor)):
        node = Node('executor_cost')
        received = []
        node.create_subscription(JointState, 'cost', received.append, qos.SAMPLES)
        pub = node.create_publisher(JointState, 'cost', qos.SAMPLES)
        executor = make()
        executor.add_node(node)
        msg = JointState(name=['a'] * 5, position=[0.0] * 5)
        seconds = []
        for _ in range(3):
            received.clear()
            batch = 150                 # below the SAMPLES depth: nothing is dropped
            total = 0.0
            while len(received) < count:
                for _ in range(batch):
                    pub.publish(msg)
                time.sleep(0.02)        # delivered into the reader's history
                start = time.perf_counter()
                want = min(count, len(received) + batch)
                while len(received) < want:
                    executor.spin_once(timeout_sec=0.1)
                total += time.perf_counter() - start
            seconds.append(total / len(received) * 1e6)
        rows.append((f'{label}: take + dispatch, no-op callback', float(np.min(seconds))))
        executor.shutdown()
        node.destroy_node()
    return rows


def main() -> int:
    """Print the breakdown as a Markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--messages', type=int, default=3000)
    parser.add_argument('--profile', default='', help='cProfile output of _on_joints')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init(domain_id=allocate_domain_id())    # its own graph: loopback traffic only
    try:
        rows = message_path(args.messages, args.profile) + executor_cost(args.messages)
    finally:
        rclpy.try_shutdown()
    print('| step (per message) | us |\n|---|---:|')
    for step, us in rows:
        print(f'| {step} | {us:.1f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
