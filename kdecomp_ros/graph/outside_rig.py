"""
An outside robot driver and tracker, not sim_arm: the real set-up of live tests and benchmarks.

Two devices on their own schedules, as on a real arm (issue "Real robot streams"):

* the driver publishes `joint_states` at `joint_state_rate_hz`, its names in its own order
  (the arm's reversed) with `gripper_joints` among them, stamped when sent, and moves the
  arm toward the newest target of `joint_command` (JointState) or `joint_trajectory`
  (JointTrajectory, last point) at `joint_speed` rad/s, every joint reaching it together;
* the tracker captures the pose at `tracker_rate_hz` on its own clock phase, loses a
  fraction `tracker_dropout` of its frames, adds `position_noise_std` (m) per axis, and
  delivers the others `tracker_delay` s late, stamped at capture or on arrival
  (`tracker_stamp`), from a best-effort publisher (as vrpn_mocap) unless `reliable_tracker`;
* with `stray_rate_hz` > 0 it is instead a second joint_states source: valid-looking states
  of the arm's joints at the fixed configuration `stray_position`, nothing else.

It answers `sim_arm/fk_query` with the exact kinematics: the evaluator's ground truth.  The
streams are published from one loop thread (no timers: the executor only takes commands
and queries), each message describing the arm at its own time.  Run it with ProcessGroup
(`module='kdecomp_ros.graph.outside_rig'`) or `python -m kdecomp_ros.graph.outside_rig
--ros-args -p robot:=puma560`.
"""

from collections import deque
import sys
import threading
import time
from typing import Optional

from geometry_msgs.msg import PoseArray, PoseStamped
import numpy as np
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from .. import contract
from ..calibration.validation import InvalidMessage, JointMap
from ..core.arm import add_pose_noise
from ..core.robot import load_robot
from ..ros import qos
from ..ros.conversions import pose_stamped, stamp_from_ns
from ..ros.fk_query import answer_msg, parse_query
from ..ros.params import (as_bool, as_float, as_float_list, as_int, as_str, as_str_list,
                          declare_parameters, ParameterError, ParamSpec)
from ..ros.spin import EXECUTOR_SPEC, run_node

__all__ = ['OutsideRig', 'SPECS', 'main']

NODE = 'outside_rig'

SPECS = [
    ParamSpec('robot', 'puma560', 'Robot preset or robot YAML file.', as_str()),
    ParamSpec('joint_state_rate_hz', 500.0, 'joint_states per second.', as_float(1.0, 2000.0)),
    ParamSpec('tracker_rate_hz', 120.0, 'Tracker frames captured per second.',
              as_float(1.0, 1000.0)),
    ParamSpec('tracker_delay', 0.008, 'Capture to delivery of a frame, s.', as_float(0.0, 1.0)),
    ParamSpec('tracker_stamp', 'capture', 'Frame stamp: capture or receive.',
              as_str(['capture', 'receive'])),
    ParamSpec('tracker_dropout', 0.03, 'Fraction of frames lost.', as_float(0.0, 1.0)),
    ParamSpec('reliable_tracker', False, 'Publish poses reliable (default best effort).',
              as_bool),
    ParamSpec('position_noise_std', 0.0002, 'Tracker noise per position axis, m.',
              as_float(0.0)),
    ParamSpec('gripper_joints', ['gripper_finger_joint'], 'Joints of another device in the '
              "driver's joint_states, at 0.", as_str_list(non_empty=False)),
    ParamSpec('joint_speed', 1.0, 'Speed of the slowest-finishing joint toward a target, '
              'rad/s.', as_float(0.0, low_open=True)),
    ParamSpec('stray_rate_hz', 0.0, '> 0: publish only stray joint states at stray_position, '
              'this often.', as_float(0.0, 1000.0)),
    ParamSpec('stray_position', [0.0], 'The stray configuration, rad (one value or one per '
              'joint).', as_float_list()),
    ParamSpec('seed', 0, 'Seed of noise and dropout.', as_int(0)),
    ParamSpec('base_frame', 'base', 'frame_id of the poses.', as_str()),
    EXECUTOR_SPEC,
]


class _Motion:
    """The arm: moves toward the target at a speed, all joints arriving together."""

    def __init__(self, q: np.ndarray, speed: float):
        self.q, self.target, self.speed = q.copy(), q.copy(), speed
        self._t: Optional[int] = None

    def at(self, t_ns: int) -> np.ndarray:
        """Advance to time t_ns (increasing) and return the joints then."""
        if self._t is not None:
            step = self.speed * (t_ns - self._t) / 1e9
            delta = self.target - self.q
            far = float(np.max(np.abs(delta)))
            self.q = self.target.copy() if far <= step else self.q + delta * (step / far)
        self._t = t_ns
        return self.q.copy()


class OutsideRig(Node):
    """The driver + tracker (or the stray source) node."""

    def __init__(self, **kwargs):
        super().__init__(NODE, **kwargs)
        self.params = p = declare_parameters(self, SPECS)
        try:
            self.robot = load_robot(p['robot'])
        except (ValueError, OSError) as exc:
            raise ParameterError(f'parameter robot: {exc}') from None
        self.joints = JointMap(self.robot.joint_names)
        self.rng = np.random.default_rng(p['seed'])
        self.motion = _Motion((self.robot.lower + self.robot.upper) / 2, p['joint_speed'])
        self._lock = threading.Lock()
        self.joint_pub = self.create_publisher(JointState, contract.JOINT_STATES, qos.SAMPLES)
        self._stop = threading.Event()
        if p['stray_rate_hz'] > 0:
            stray = np.broadcast_to(np.asarray(p['stray_position'], float), (self.robot.n,))
            loop = threading.Thread(target=self._stray_loop, args=(stray.copy(),), daemon=True)
        else:
            self.pose_pub = self.create_publisher(
                PoseStamped, contract.END_EFFECTOR_POSE,
                qos.SAMPLES if p['reliable_tracker'] else qos_profile_sensor_data)
            self.answer_pub = self.create_publisher(PoseArray, 'sim_arm/fk_answer', qos.QUERY)
            self.create_subscription(JointTrajectory, 'sim_arm/fk_query', self._on_query,
                                     qos.QUERY)
            self.create_subscription(JointState, contract.JOINT_COMMAND, self._on_command,
                                     qos.COMMAND)
            self.create_subscription(JointTrajectory, contract.JOINT_TRAJECTORY,
                                     self._on_trajectory, qos.COMMAND)
            loop = threading.Thread(target=self._loop, daemon=True)
        loop.start()

    def destroy_node(self):
        """Stop the publishing loop first."""
        self._stop.set()
        return super().destroy_node()

    def _set_target(self, names, positions) -> None:
        try:
            q = self.joints.positions(names, positions)
        except InvalidMessage:
            return
        with self._lock:
            self.motion.target = np.clip(q, self.robot.lower, self.robot.upper)

    def _on_command(self, msg: JointState) -> None:
        self._set_target(msg.name, msg.position)

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        if msg.points:
            self._set_target(msg.joint_names, msg.points[-1].positions)

    def _on_query(self, msg: JointTrajectory) -> None:
        try:
            q = parse_query(msg, self.joints)
        except InvalidMessage:
            return
        self.answer_pub.publish(answer_msg(msg, self.robot.fk(q), self.params['base_frame']))

    def _joint_state(self, stamp_ns: int, q: np.ndarray, extra) -> JointState:
        # The driver's own order: the arm's joints reversed, the other device's in between.
        names = list(reversed(self.robot.joint_names))
        values = list(reversed(q.tolist()))
        half = len(names) // 2
        msg = JointState(name=names[:half] + list(extra) + names[half:],
                         position=values[:half] + [0.0] * len(extra) + values[half:])
        msg.header.stamp = stamp_from_ns(stamp_ns)
        return msg

    def _loop(self) -> None:
        """Publish both devices' messages, each at its time; the arm moves in between."""
        p = self.params
        joint_ns, pose_ns = int(1e9 / p['joint_state_rate_hz']), int(1e9 / p['tracker_rate_hz'])
        delay_ns = int(round(p['tracker_delay'] * 1e9))
        start = time.time_ns()
        next_joint, next_capture = start, start + pose_ns // 3     # the tracker's own phase
        in_flight = deque()                                        # (delivery, capture, T)
        while not self._stop.is_set():
            due = min(next_joint, next_capture, in_flight[0][0] if in_flight else next_joint)
            wait = (due - time.time_ns()) / 1e9
            if wait > 0:
                time.sleep(wait)
            with self._lock:
                q = self.motion.at(due)
            if due == next_joint:
                self.joint_pub.publish(self._joint_state(due, q, p['gripper_joints']))
                next_joint += joint_ns
            if due == next_capture:
                next_capture += pose_ns
                if self.rng.random() >= p['tracker_dropout']:
                    T = add_pose_noise(self.robot.fk(q[None]), p['position_noise_std'], 0.0,
                                       self.rng)[0]
                    in_flight.append((due + delay_ns, due, T))
            while in_flight and in_flight[0][0] <= due:
                delivery, capture, T = in_flight.popleft()
                stamp = capture if p['tracker_stamp'] == 'capture' else delivery
                self.pose_pub.publish(pose_stamped(T, stamp, p['base_frame']))

    def _stray_loop(self, q: np.ndarray) -> None:
        period = 1.0 / self.params['stray_rate_hz']
        while not self._stop.wait(period):
            self.joint_pub.publish(self._joint_state(time.time_ns(), q, ()))


def main(args=None) -> int:
    """Run the rig; exit status 1 when it cannot start."""
    return run_node(OutsideRig, NODE, args)


if __name__ == '__main__':
    sys.exit(main())
