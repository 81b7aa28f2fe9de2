"""
Commanding the arm in the offline phase: a JointState target or a one-point trajectory.

sim_arm takes a sensor_msgs/JointState on `joint_command`; a real arm's
joint_trajectory_controller takes a trajectory_msgs/JointTrajectory on `joint_trajectory`.
The learner's `command_type` picks one; a trajectory's single point is reached after the
largest joint move over `command_speed`, so the controller moves no joint faster.  When a
target counts as reached (settle_*) is declared here too: the offline phase's parameters.
"""

from typing import Callable, Optional

import numpy as np
from rclpy.duration import Duration
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from . import qos
from .params import as_float, as_int, as_str, ParamSpec
from .. import contract

__all__ = ['Command', 'OFFLINE_SPECS', 'command_publisher']

# target (n,), where the arm is now (n,) or None -> publish the command
Command = Callable[[np.ndarray, Optional[np.ndarray]], None]

# s: the shortest time_from_start of a trajectory command (a controller refuses 0)
MIN_MOVE_TIME = 0.1

# The offline phase's parameters: when a target is reached, how it is commanded.
OFFLINE_SPECS = [
    ParamSpec('settle_tolerance', 0.0001, 'Offline phase: a target is reached when every '
              'joint stays this close to it for settle_time, rad (real arms: docs/'
              'REAL_ROBOT.md).', as_float(0.0, low_open=True)),
    ParamSpec('settle_time', 0.3, 'Offline phase: how long the joints must stay within '
              'settle_tolerance; the poses captured meanwhile are averaged, s.',
              as_float(0.0)),
    ParamSpec('settle_poses', 5, 'Offline phase: fewest poses in the settled window of an '
              'observation.', as_int(1)),
    ParamSpec('settle_timeout', 5.0, 'Offline phase: longest wait for a settled observation '
              'of one target (retried once), s.', as_float(0.0, low_open=True)),
    ParamSpec('command_type', contract.COMMAND_JOINT_STATE, 'Offline phase targets: '
              'joint_state (sensor_msgs/JointState on joint_command) or joint_trajectory '
              '(one-point trajectory_msgs/JointTrajectory on joint_trajectory, as a '
              'joint_trajectory_controller takes it).', as_str(contract.COMMAND_TYPES)),
    ParamSpec('command_speed', 0.5, 'joint_trajectory commands: time_from_start is the '
              'largest joint move over this speed, rad/s.', as_float(0.0, low_open=True)),
]


def command_publisher(node, joint_names, command_type: str, speed: float) -> Command:
    """Create the publisher of `command_type` on `node`; return the function that commands."""
    names = list(joint_names)
    if command_type == contract.COMMAND_JOINT_STATE:
        pub = node.create_publisher(JointState, contract.JOINT_COMMAND, qos.COMMAND)

        def joint_state(target: np.ndarray, start: Optional[np.ndarray]) -> None:
            msg = JointState(name=names, position=np.asarray(target, dtype=float).tolist())
            msg.header.stamp = node.get_clock().now().to_msg()
            pub.publish(msg)
        return joint_state
    pub = node.create_publisher(JointTrajectory, contract.JOINT_TRAJECTORY, qos.COMMAND)

    def trajectory(target: np.ndarray, start: Optional[np.ndarray]) -> None:
        target = np.asarray(target, dtype=float)
        move = 0.0 if start is None else float(np.max(np.abs(target - start)))
        duration = Duration(seconds=max(move / speed, MIN_MOVE_TIME))
        pub.publish(JointTrajectory(joint_names=names, points=[JointTrajectoryPoint(
            positions=target.tolist(), time_from_start=duration.to_msg())]))
    return trajectory
