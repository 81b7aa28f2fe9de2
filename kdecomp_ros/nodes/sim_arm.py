"""
sim_arm: a simulated serial arm and its end-effector tracker, as a real set-up is two devices.

The arm moves toward the last target (at `max_joint_velocity`, for the time that passed) of
`joint_command` (JointState) or `joint_trajectory` (JointTrajectory: the last point), and its
driver publishes `joint_states` at `joint_state_rate_hz`, `extra_joints` (a gripper finger,
say) at 0 after the arm's.  The tracker captures `end_effector_pose` at `tracker_rate_hz`, loses
a fraction `tracker_dropout` of its frames (occlusion) and delivers the others `tracker_delay`
late, stamped at capture or on arrival (`tracker_stamp`); frame `base_frame`.  `tracker_rate_hz`
0 is the idealised set-up: a pose with every joint state, with its stamp.  The pose is the true
kinematics, deformed by `tool_offset` / `encoder_offset` (settable at run time), plus the
configured noise.  `~/fk_query` -> `~/fk_answer` answers the noise-free deformed kinematics at
given joints: ground truth for the evaluator only.  The robot, undeformed, is published on
`robot_description` (URDF).
"""

from collections import deque
import sys
from typing import Callable, List, Tuple

from geometry_msgs.msg import PoseArray, PoseStamped
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ..calibration.validation import InvalidMessage, JointMap
from ..core.arm import add_pose_noise
from ..core.robot import load_robot
from ..ros import description, qos
from ..ros.conversions import pose_stamped, stamp_from_ns
from ..ros.fk_query import answer_msg, parse_query
from ..ros.params import (as_float, as_float_list, as_int, as_str, as_str_list,
                          declare_parameters, on_set_parameters, ParameterError, ParamSpec)
from ..ros.spin import EXECUTOR_SPEC, run_node
from ..ros.stream_params import link_specs

__all__ = ['DelayedTracker', 'SPECS', 'SimArm', 'main']

SPECS = [
    ParamSpec('robot', 'paper5', 'Robot: a preset name (config/robots), a DH robot YAML or '
              'a URDF file.', as_str()),
    *link_specs(),
    ParamSpec('joint_state_rate_hz', 500.0, 'joint_states published per second (the '
              "driver's rate).", as_float(0.0, 10000.0, low_open=True)),
    ParamSpec('tracker_rate_hz', 120.0, 'end_effector_pose frames captured per second; 0: one '
              'pose with every joint state, with its stamp (no delay, no dropout).',
              as_float(0.0, 10000.0)),
    ParamSpec('tracker_delay', 0.008, 'Delay from capture to delivery of a tracker frame, s.',
              as_float(0.0, 1.0)),
    ParamSpec('tracker_stamp', 'receive', 'Stamp of a tracker frame: capture (its capture '
              'time) or receive (its arrival, tracker_delay later).',
              as_str(['capture', 'receive'])),
    ParamSpec('tracker_dropout', 0.03, 'Fraction of tracker frames lost (occlusion).',
              as_float(0.0, 1.0)),
    ParamSpec('extra_joints', [], "Joints published at 0 after the arm's in joint_states "
              '(e.g. a gripper finger).', as_str_list(non_empty=False)),
    ParamSpec('max_joint_velocity', 1.0, 'Joint speed toward the target (joint_command or '
              'joint_trajectory), rad/s per joint; 0 moves at once.', as_float(0.0)),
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
    EXECUTOR_SPEC,
]


class DelayedTracker:
    """A tracker's timing: capture at a rate, lose some frames, deliver the rest late."""

    def __init__(self, rate_hz: float, delay: float, stamp_at_capture: bool, dropout: float,
                 rng: np.random.Generator):
        self.period_ns = int(round(1e9 / rate_hz))
        self.delay_ns = int(round(delay * 1e9))
        self.stamp_at_capture = stamp_at_capture
        self.dropout = dropout
        self.rng = rng
        self._next_ns = None
        self._in_flight: deque = deque()     # (delivery ns, capture ns, pose)

    def tick(self, now_ns: int, observe: Callable[[], np.ndarray],
             slack_ns: int = 0) -> List[Tuple[int, object]]:
        """Capture when due (within slack_ns); return the frames (stamp ns, pose) delivered."""
        if self._next_ns is None or abs(now_ns - self._next_ns) > self.period_ns:
            self._next_ns = now_ns           # first tick, or the clock stalled or jumped
        if now_ns >= self._next_ns - slack_ns:
            self._next_ns += self.period_ns
            pose = observe()
            if self.rng.random() >= self.dropout:
                self._in_flight.append((now_ns + self.delay_ns, now_ns, pose))
        delivered = []
        while self._in_flight and self._in_flight[0][0] <= now_ns:
            delivery, capture, pose = self._in_flight.popleft()
            delivered.append((capture if self.stamp_at_capture else delivery, pose))
        return delivered


class SimArm(Node):
    """The simulated robot node."""

    def __init__(self, **kwargs):
        super().__init__('sim_arm', **kwargs)
        self.params = p = declare_parameters(self, SPECS)
        # A RobotFileError (a UserInputError) names the file and what is wrong with it.
        self.robot = load_robot(p['robot'], p['base_link'] or None, p['tip_link'] or None)
        clash = sorted(set(p['extra_joints']) & set(self.robot.joint_names))
        if clash:
            raise ParameterError(f'parameter extra_joints: {clash} are joints of the arm')
        self.joints = JointMap(self.robot.joint_names)
        self.true_robot = self._deformed(p['tool_offset'], p['encoder_offset'])
        self.rng = np.random.default_rng(p['seed'])
        self.q = np.nan_to_num((self.robot.lower + self.robot.upper) / 2.0)  # continuous: 0
        self.target = self.q.copy()
        self.rejected = {}
        self.tracker = DelayedTracker(p['tracker_rate_hz'], p['tracker_delay'],
                                      p['tracker_stamp'] == 'capture', p['tracker_dropout'],
                                      self.rng) if p['tracker_rate_hz'] > 0 else None
        # One simulation tick serves both devices, at the faster one's rate.
        self.dt = 1.0 / max(p['joint_state_rate_hz'], p['tracker_rate_hz'])
        self.joint_period_ns = int(round(1e9 / p['joint_state_rate_hz']))
        # A tick is due within half a tick of its time: timer jitter must not skip one.
        self.slack_ns, self._next_joint_ns, self._last_tick_ns = int(self.dt * 0.5e9), None, 0
        self.joint_pub = self.create_publisher(JointState, 'joint_states', qos.SAMPLES)
        self.pose_pub = self.create_publisher(PoseStamped, 'end_effector_pose', qos.SAMPLES)
        self.answer_pub = self.create_publisher(PoseArray, '~/fk_answer', qos.QUERY)
        self.create_subscription(JointState, 'joint_command', lambda msg: self._set_target(
            'joint_command', msg.name, msg.position), qos.COMMAND)
        self.create_subscription(JointTrajectory, 'joint_trajectory', self._on_trajectory,
                                 qos.COMMAND)
        self.create_subscription(JointTrajectory, '~/fk_query', self._on_query, qos.QUERY)
        self.description_pub = description.publish_description(self, self.robot.description)
        on_set_parameters(self, SPECS, self._apply)
        self.create_timer(self.dt, self._tick)
        tracker = (f'tracker {p["tracker_rate_hz"]:g} Hz, {p["tracker_delay"] * 1e3:g} ms late'
                   if self.tracker else 'a pose with every joint state')
        self.get_logger().info(f'{self.robot.name}: {self.robot.n} joints at '
                               f'{p["joint_state_rate_hz"]:g} Hz, {tracker}')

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

    def _set_target(self, what: str, names, positions) -> None:
        try:
            q = self.joints.positions(names, positions)
            if np.any(q < self.robot.lower - 1e-9) or np.any(q > self.robot.upper + 1e-9):
                raise InvalidMessage('out_of_range', f'{q.tolist()} outside the joint ranges')
        except InvalidMessage as exc:
            self._reject(what, exc)
            return
        self.target = q

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        # The arm moves at max_joint_velocity: only where the trajectory ends matters.
        if not msg.points:
            self._reject('joint_trajectory', InvalidMessage('no_points', 'empty trajectory'))
            return
        self._set_target('joint_trajectory', msg.joint_names, msg.points[-1].positions)

    def _observe(self) -> np.ndarray:
        T = add_pose_noise(self.true_robot.fk(self.q[None]), self.params['position_noise_std'],
                           self.params['orientation_noise_std'], self.rng)
        return T[0]

    def _publish_pose(self, stamp_ns: int, T: np.ndarray) -> None:
        self.pose_pub.publish(pose_stamped(T, stamp_ns, self.params['base_frame']))

    def _joint_is_due(self, now: int) -> bool:
        """Tell whether the driver publishes on this tick (every tick when it sets the pace)."""
        if self.params['joint_state_rate_hz'] >= self.params['tracker_rate_hz']:
            return True
        if self._next_joint_ns is None or abs(now - self._next_joint_ns) > self.joint_period_ns:
            self._next_joint_ns = now                # first tick, or the clock stalled or jumped
        if now < self._next_joint_ns - self.slack_ns:
            return False
        self._next_joint_ns += self.joint_period_ns
        return True

    def _tick(self) -> None:
        """Move for the time that passed (a loaded machine ticks late; 0.1 s at most), publish."""
        now = self.get_clock().now().nanoseconds
        elapsed = min(max(now - self._last_tick_ns, 0) / 1e9, 0.1) if self._last_tick_ns else 0
        self._last_tick_ns = now
        step = self.params['max_joint_velocity'] * elapsed
        delta = self.target - self.q
        if self.params['max_joint_velocity'] <= 0 or np.all(np.abs(delta) <= step):
            self.q = self.target.copy()
        else:
            self.q = self.q + np.clip(delta, -step, step)
        if self._joint_is_due(now):
            extra = self.params['extra_joints']
            joints = JointState(name=self.robot.joint_names + extra,
                                position=self.q.tolist() + [0.0] * len(extra))
            joints.header.stamp = stamp_from_ns(now)
            self.joint_pub.publish(joints)
            if self.tracker is None:
                self._publish_pose(now, self._observe())
        if self.tracker is not None:
            for stamp, T in self.tracker.tick(now, self._observe, self.slack_ns):
                self._publish_pose(stamp, T)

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
