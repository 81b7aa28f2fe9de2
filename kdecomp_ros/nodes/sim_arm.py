"""
sim_arm: a simulated serial arm and its end-effector tracker.

Every tick it moves the joints toward the last `joint_command` (at `max_joint_velocity`)
and publishes `joint_states` and `end_effector_pose` with one shared stamp; the pose is the
true kinematics, deformed by `tool_offset` / `encoder_offset` (settable at run time), plus
the configured noise.  `~/fk_query` -> `~/fk_answer` answers the noise-free deformed
kinematics at given joints: ground truth for the evaluator only.
"""

import sys

from geometry_msgs.msg import PoseArray, PoseStamped
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ..calibration.validation import InvalidMessage, JointMap
from ..core.arm import add_pose_noise
from ..core.robot import load_robot
from ..ros import qos
from ..ros.conversions import pose_msgs_from_matrices
from ..ros.fk_query import answer_msg, parse_query
from ..ros.params import (as_float, as_float_list, as_int, as_str, declare_parameters,
                          on_set_parameters, ParameterError, ParamSpec)
from ..ros.spin import run_node

__all__ = ['SPECS', 'SimArm', 'main']

SPECS = [
    ParamSpec('robot', 'paper5', 'Robot preset name (config/robots) or path to a robot YAML '
              'file.', as_str()),
    ParamSpec('rate_hz', 100.0, 'Ticks per second: one joint_states + end_effector_pose pair '
              'each.', as_float(0.0, 10000.0, low_open=True)),
    ParamSpec('max_joint_velocity', 1.0, 'Joint speed toward joint_command, rad/s per joint; '
              '0 moves at once.', as_float(0.0)),
    ParamSpec('position_noise_std', 0.0, 'Std of the Gaussian noise on each position axis of '
              'end_effector_pose, m.', as_float(0.0)),
    ParamSpec('orientation_noise_std', 0.0, 'Std of the random rotation (per axis) applied '
              'to end_effector_pose, rad.', as_float(0.0)),
    ParamSpec('tool_offset', [0.0, 0.0, 0.0], 'Tool translation added in the last frame, '
              'xyz in m (settable at run time).', as_float_list([3]), dynamic=True),
    ParamSpec('encoder_offset', [0.0], 'Encoder offsets, rad: one per joint or one for all; '
              'the pose seen at reported q is K(q + offset) (settable at run time).',
              as_float_list(), dynamic=True),
    ParamSpec('seed', 0, 'Seed of the pose noise.', as_int(0)),
    ParamSpec('base_frame', 'base', 'frame_id of end_effector_pose and fk_answer.', as_str()),
]


class SimArm(Node):
    """The simulated robot node."""

    def __init__(self, **kwargs):
        super().__init__('sim_arm', **kwargs)
        self.params = declare_parameters(self, SPECS)
        try:
            self.robot = load_robot(self.params['robot'])
        except (ValueError, OSError) as exc:
            raise ParameterError(f'parameter robot: {exc}') from None
        self.joints = JointMap(self.robot.joint_names)
        self.true_robot = self._deformed(self.params['tool_offset'],
                                         self.params['encoder_offset'])
        self.rng = np.random.default_rng(self.params['seed'])
        self.q = (self.robot.lower + self.robot.upper) / 2.0
        self.target = self.q.copy()
        self.rejected = {}
        self.dt = 1.0 / self.params['rate_hz']
        self.joint_pub = self.create_publisher(JointState, 'joint_states', qos.SAMPLES)
        self.pose_pub = self.create_publisher(PoseStamped, 'end_effector_pose', qos.SAMPLES)
        self.answer_pub = self.create_publisher(PoseArray, '~/fk_answer', qos.QUERY)
        self.create_subscription(JointState, 'joint_command', self._on_command, qos.COMMAND)
        self.create_subscription(JointTrajectory, '~/fk_query', self._on_query, qos.QUERY)
        on_set_parameters(self, SPECS, self._apply)
        self.create_timer(self.dt, self._tick)
        self.get_logger().info(f'{self.robot.name}: {self.robot.n} joints at '
                               f'{self.params["rate_hz"]:g} Hz')

    def _deformed(self, tool, encoder):
        """Return the true robot under a deformation; ValueError when it does not fit."""
        if len(encoder) not in (1, self.robot.n):
            raise ValueError(f'encoder_offset needs 1 or {self.robot.n} values, '
                             f'got {len(encoder)}')
        return self.robot.with_tool(tool).with_encoder_offset(
            np.broadcast_to(np.asarray(encoder, float), (self.robot.n,)))

    def _apply(self, changes):
        """Deform the simulated robot at run time (all changes or none)."""
        tool = changes.get('tool_offset', self.params['tool_offset'])
        encoder = changes.get('encoder_offset', self.params['encoder_offset'])
        try:
            robot = self._deformed(tool, encoder)
        except ValueError as exc:
            return str(exc)
        self.true_robot = robot
        self.params.update(changes)
        self.get_logger().info(f'deformation now tool_offset={tool} encoder_offset={encoder}')
        return None

    def _reject(self, what: str, exc: InvalidMessage) -> None:
        key = f'{what}/{exc.reason}'
        self.rejected[key] = self.rejected.get(key, 0) + 1
        self.get_logger().warning(f'ignored {what} ({exc}); {self.rejected[key]} so far',
                                  throttle_duration_sec=1.0)

    def _on_command(self, msg: JointState) -> None:
        try:
            q = self.joints.joint_state(msg)
            if np.any(q < self.robot.lower - 1e-9) or np.any(q > self.robot.upper + 1e-9):
                raise InvalidMessage('out_of_range', f'{q.tolist()} outside the joint ranges')
        except InvalidMessage as exc:
            self._reject('joint_command', exc)
            return
        self.target = q

    def _tick(self) -> None:
        step = self.params['max_joint_velocity'] * self.dt
        delta = self.target - self.q
        if step <= 0 or np.all(np.abs(delta) <= step):
            self.q = self.target.copy()
        else:
            self.q = self.q + np.clip(delta, -step, step)
        T = add_pose_noise(self.true_robot.fk(self.q[None]), self.params['position_noise_std'],
                           self.params['orientation_noise_std'], self.rng)
        stamp = self.get_clock().now().to_msg()
        joints = JointState(name=self.robot.joint_names, position=self.q.tolist())
        joints.header.stamp = stamp
        pose = PoseStamped(pose=pose_msgs_from_matrices(T)[0])
        pose.header.stamp = stamp
        pose.header.frame_id = self.params['base_frame']
        self.joint_pub.publish(joints)
        self.pose_pub.publish(pose)

    def _on_query(self, msg: JointTrajectory) -> None:
        try:
            q = parse_query(msg, self.joints)
        except InvalidMessage as exc:
            self._reject('fk_query', exc)
            return
        self.answer_pub.publish(answer_msg(msg, self.true_robot.fk(q),
                                           self.params['base_frame']))


def main(args=None) -> int:
    """Run sim_arm; exit status 1 when it cannot start."""
    return run_node(SimArm, 'sim_arm', args)


if __name__ == '__main__':
    sys.exit(main())
