"""
A light stand-in for a robot driver + tracker: the load generator of the rate benchmarks.

Publishes, per namespace, `joint_states` at `joint_rate` and `end_effector_pose` at
`pose_rate` on their own schedules with their own stamps, as a real set-up does (issue
"Real robot streams"): the pose ticks never coincide with joint ticks, and a
pose shows the arm `pose_lag` s before it is published, stamped at that capture time, so
its stamp is a few ms behind the joint states' and never equal to one.  Every message is
stamped with its scheduled time (the device's clock) and describes the arm at that time:
one slow sinusoid per joint inside its range, poses by the robot's analytic forward
kinematics.  It also answers `sim_arm/fk_query` (the evaluator's ground truth).

Much lighter than sim_arm (which reaches ~790 Hz): the messages are built before the run,
the publishing loop has no executor.  A message it could not send within `max_late` s of
its time is skipped (a driver does not queue old states), and only what was sent is
recorded: at the end the stamps sent (ns) go to `--stamps` (.npz, `joint_<ns>` and
`pose_<ns>`) with the lateness of each joint state, so a benchmark can tell which joint
states were answered.  Reused by benchmarks/throughput.py and meant for a live test:

    .venv/bin/python benchmarks/driver_load.py --joint-rate 1000 --pose-rate 250 \
        --seconds 10 [--namespaces r0,r1] [--stamps out.npz]
"""

import argparse
import sys
import threading
import time
from typing import Dict, List, Sequence

from geometry_msgs.msg import PoseArray, PoseStamped
from kdecomp_ros.calibration.validation import InvalidMessage, JointMap
from kdecomp_ros.core.robot import load_robot, Robot
from kdecomp_ros.graph.motion import smooth_configuration
from kdecomp_ros.ros import qos
from kdecomp_ros.ros.conversions import pose_msgs_from_matrices, stamp_from_ns
from kdecomp_ros.ros.fk_query import answer_msg, parse_query
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

__all__ = ['DriverLoad', 'trajectory']


def trajectory(robot: Robot, t: np.ndarray, seed: int = 0) -> np.ndarray:
    """Return a smooth joint trajectory at times t (s): (len(t), n), inside the ranges."""
    return smooth_configuration(robot.lower, robot.upper, t, seed)


class _Arm:
    """One namespace: its publishers, its prebuilt messages and what it sent."""

    def __init__(self, node: Node, namespace: str, robot: Robot, frame: str):
        prefix = f'/{namespace}/' if namespace else '/'
        self.robot, self.frame = robot, frame
        self.joints_pub = node.create_publisher(JointState, prefix + 'joint_states',
                                                qos.SAMPLES)
        self.pose_pub = node.create_publisher(PoseStamped, prefix + 'end_effector_pose',
                                              qos.SAMPLES)
        self.answer_pub = node.create_publisher(PoseArray, prefix + 'sim_arm/fk_answer',
                                                qos.QUERY)
        node.create_subscription(JointTrajectory, prefix + 'sim_arm/fk_query', self._on_query,
                                 qos.QUERY)
        self.joint_map = JointMap(robot.joint_names)
        self.sent: Dict[str, List[int]] = {'joint': [], 'pose': [], 'late': []}

    def _on_query(self, msg: JointTrajectory) -> None:
        try:
            q = parse_query(msg, self.joint_map)
        except InvalidMessage:
            return
        self.answer_pub.publish(answer_msg(msg, self.robot.fk(q), self.frame))


class DriverLoad:
    """Driver + tracker streams for `namespaces`, published from a loop on its own thread."""

    def __init__(self, robot: Robot, namespaces: Sequence[str], joint_rate: float,
                 pose_rate: float, pose_lag: float = 0.004, max_late: float = 0.005,
                 frame: str = 'base'):
        self.robot, self.namespaces = robot, list(namespaces)
        self.joint_rate, self.pose_rate = joint_rate, pose_rate
        self.pose_lag, self.max_late = pose_lag, max_late
        self.node = Node('driver_load')
        self.arms = [_Arm(self.node, ns, robot, frame) for ns in self.namespaces]
        self.frame = frame
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(self.node)
        self._stop = threading.Event()
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._spinner.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and rclpy.ok():
            self._executor.spin_once(timeout_sec=0.1)

    def _events(self, seconds: float) -> list:
        """Return the run's messages in time order: (ns from the start, arm, is_pose, msg)."""
        events = []
        joint_t = np.arange(0.0, seconds, 1.0 / self.joint_rate)
        # The tracker's clock is its own: its ticks never fall on a joint state's.
        pose_t = np.arange(0.5 / self.pose_rate + 0.37 / self.joint_rate, seconds,
                           1.0 / self.pose_rate)
        for index, _ in enumerate(self.arms):
            for t, q in zip(joint_t, trajectory(self.robot, joint_t, index).tolist()):
                msg = JointState(name=self.robot.joint_names, position=q)
                events.append((int(t * 1e9), index, False, msg))
            capture = pose_t - self.pose_lag
            poses = pose_msgs_from_matrices(self.robot.fk(trajectory(self.robot, capture,
                                                                     index)))
            for t, pose in zip(capture, poses):
                msg = PoseStamped(pose=pose)
                msg.header.frame_id = self.frame
                # Published pose_lag after its capture: the tracker's latency.
                events.append((int((t + self.pose_lag) * 1e9), index, True, msg))
        events.sort(key=lambda e: e[0])
        return events

    def run(self, seconds: float, lead: float = 1.0) -> None:
        """Publish for `seconds`, starting `lead` s after the messages are built."""
        events = self._events(seconds)
        start_ns = time.time_ns() + int(lead * 1e9)
        max_late = int(self.max_late * 1e9)
        for offset, index, is_pose, msg in events:
            due = start_ns + offset
            wait = (due - time.time_ns()) / 1e9
            if wait > 0:
                time.sleep(wait)
            late = time.time_ns() - due
            if late > max_late:
                continue                      # a driver skips, it does not queue
            arm = self.arms[index]
            if is_pose:
                stamp = due - int(self.pose_lag * 1e9)
                msg.header.stamp = stamp_from_ns(stamp)
                arm.pose_pub.publish(msg)
                arm.sent['pose'].append(stamp)
            else:
                msg.header.stamp = stamp_from_ns(due)
                arm.joints_pub.publish(msg)
                arm.sent['joint'].append(due)
                arm.sent['late'].append(late)

    def save(self, path: str) -> None:
        """Write the stamps sent (and each joint state's lateness, ns) per namespace."""
        arrays = {}
        for ns, arm in zip(self.namespaces, self.arms):
            for key, values in arm.sent.items():
                arrays[f'{key}_{ns}'] = np.array(values, dtype=np.int64)
        np.savez(path, **arrays)

    def close(self) -> None:
        """Stop answering queries and destroy the node."""
        self._stop.set()
        self._spinner.join()
        self._executor.shutdown()
        self.node.destroy_node()


def main(argv=None) -> int:
    """Run the load for `--seconds` and write the stamps sent."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--robot', default='paper5')
    parser.add_argument('--joint-rate', type=float, default=1000.0, help='joint_states, Hz')
    parser.add_argument('--pose-rate', type=float, default=250.0, help='tracker, Hz')
    parser.add_argument('--pose-lag', type=float, default=0.004,
                        help='tracker latency: capture stamp to publication, s')
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--lead', type=float, default=1.0,
                        help='s from the messages being built to the first one')
    parser.add_argument('--namespaces', default='', help='comma list; empty: the root')
    parser.add_argument('--stamps', default='', help='.npz file for the stamps sent')
    argv = sys.argv if argv is None else argv
    args = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    load = DriverLoad(load_robot(args.robot), args.namespaces.split(','), args.joint_rate,
                      args.pose_rate, args.pose_lag)
    try:
        load.run(args.seconds, args.lead)
        if args.stamps:
            load.save(args.stamps)
    finally:
        load.close()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
