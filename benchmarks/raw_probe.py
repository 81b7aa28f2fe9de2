"""
Echo each joint state's stamp at once: the raw rclpy baseline of the rate benchmarks.

A node with the learner's subscriptions (joint_states, end_effector_pose;
qos.SAMPLE_SUBSCRIPTION) and nothing else: every joint state is answered on
`raw_echo/predicted_pose` by a PoseStamped carrying its stamp, poses are only received.
What the learner adds on top of this (validation, prediction, pairing, learning, logging)
is what benchmarks/throughput.py reports as the ratio learner / raw.  `--executor events`
spins it with rclpy's EventsExecutor instead of the SingleThreadedExecutor the nodes use
(ros/spin.py).

    .venv/bin/python benchmarks/raw_probe.py [--executor single|events] [--ros-args ...]
"""

import argparse
import sys

from geometry_msgs.msg import PoseStamped
from kdecomp_ros.ros import qos
from probe_spin import run_until_signal
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

EXECUTORS = {'single': SingleThreadedExecutor, 'events': EventsExecutor}


class RawEcho(Node):
    """Echo each joint state's stamp on raw_echo/predicted_pose; count the poses."""

    def __init__(self):
        super().__init__('raw_echo')
        self.poses = 0
        self.echo_pub = self.create_publisher(PoseStamped, '~/predicted_pose', qos.SAMPLES)
        self.create_subscription(JointState, 'joint_states', self._on_joints,
                                 qos.SAMPLE_SUBSCRIPTION)
        self.create_subscription(PoseStamped, 'end_effector_pose', self._on_pose,
                                 qos.SAMPLE_SUBSCRIPTION)

    def _on_joints(self, msg: JointState) -> None:
        out = PoseStamped()
        out.header.stamp = msg.header.stamp
        self.echo_pub.publish(out)

    def _on_pose(self, msg: PoseStamped) -> None:
        self.poses += 1


def main(argv=None) -> int:
    """Spin the echo until SIGINT."""
    argv = sys.argv if argv is None else argv
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--executor', choices=sorted(EXECUTORS), default='single')
    args = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    return run_until_signal(RawEcho, EXECUTORS[args.executor], argv)


if __name__ == '__main__':
    sys.exit(main())
