"""
learner: learns the forward kinematics from joint_states + end_effector_pose only.

It knows joint names and ranges, never the DH parameters.  Its joints are taken by name
from any joint_states message (others ignored); each pose is paired with the joints
interpolated at its capture time and learned online in `mode` (Algorithm 3 or its N2-only
/ N1-only restrictions, or not at all when `frozen`), its prediction before the update
published on `~/sample_prediction`; every joint state is answered on `~/predicted_pose`.
`~/start_offline_phase` runs the learner type's offline recipe through a CommandedArm that
commands `joint_command` or `joint_trajectory` (command_type) and waits for settled
observations; online learning pauses meanwhile, and the new model replaces the old one
only when the phase succeeds.  All of that is the ROS-free
calibration.session.CalibrationSession: this node converts messages and wires callbacks.
"""

import sys
import threading

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from .. import contract
from ..calibration.config import ConfigError, SessionConfig
from ..calibration.offline_phase import ArmTimeout
from ..calibration.session import CalibrationSession
from ..calibration.validation import check_pose, InvalidMessage, JointMap, Rejections
from ..core.factory import LEARNER_TYPES
from ..core.training import MODES
from ..ros import qos
from ..ros.commands import command_publisher, OFFLINE_SPECS
from ..ros.conversions import pose_msgs_from_matrices, stamp_from_ns, stamp_ns
from ..ros.diagnostics import make_status, OK, WARN
from ..ros.fk_query import serve_fk_queries
from ..ros.params import (as_bool, as_float, as_float_list, as_int, as_int_or_list, as_str,
                          declare_parameters, on_set_parameters, ParamSpec)
from ..ros.spin import run_node
from ..ros.stream_params import joint_specs, stream_specs

__all__ = ['Learner', 'SPECS', 'main']

SPECS = [
    ParamSpec('mode', 'concurrent', 'Online learning: concurrent (Algorithm 3), n2_only, '
              'n1_only or frozen (settable at run time).', as_str(MODES), dynamic=True),
    ParamSpec('learner_type', 'psom', f'Chain learner: {", ".join(LEARNER_TYPES)} (gmm '
              'learns offline only, so needs mode frozen).', as_str(LEARNER_TYPES)),
    ParamSpec('chains', 2, 'Number of chains d of the decomposition.', as_int(1)),
    ParamSpec('grid', [5], 'Offline grid: nodes per joint, one value for all joints or one '
              'per joint.', as_int_or_list(1)),
    ParamSpec('node_spacing', 'chebyshev', 'Grid node spacing: chebyshev or equidistant.',
              as_str(('chebyshev', 'equidistant'))),
    ParamSpec('learning_rate', [], 'Online rate per chain; empty: the core defaults (1/d '
              'each when concurrent, 1 for the learning chain otherwise) (settable at run '
              'time).', as_float_list(low=0.0, high=1.0), dynamic=True),
    ParamSpec('reference', [], 'Reference configuration of Algorithms 1-2, rad, one per '
              'joint; empty: the middle of every joint range.', as_float_list()),
    *joint_specs(),
    ParamSpec('joint_range_margin', 0.1, 'Joint states further than this outside '
              'joint_lower/joint_upper are refused (out_of_range), rad.', as_float(0.0)),
    ParamSpec('model_path', '', 'Model file (.npz): loaded at start when it exists, written by '
              '~/save_model; empty: none.', as_str()),
    *stream_specs('joint_states / end_effector_pose pair', 'Expected frame_id of '
                  'end_effector_pose; frame of predicted_pose and fk_answer.'),
    ParamSpec('estimate_time_offset', True, 'Refine pose_time_offset online against the '
              'model once trained; the estimate is used only once it is confident.', as_bool),
    ParamSpec('tracker_timeout', 1.0, 'No end_effector_pose for this long while joint states '
              'arrive is a WARN (tracker_silent), s.', as_float(0.0, low_open=True)),
    *OFFLINE_SPECS,
    ParamSpec('seed', 0, 'Offline phase: seed of the random configurations a training recipe '
              'visits.', as_int(0)),
    ParamSpec('ik_restarts', 8, 'IK on ~/ik_goal: damped-least-squares restarts (the first '
              'from the newest joint state).', as_int(1)),
    ParamSpec('ik_orientation_weight', 0.5, 'IK: weight of the orientation error, m/rad (0: '
              'position only).', as_float(0.0)),
    ParamSpec('ik_tolerance', 1e-4, 'IK: a solution whose model position residual exceeds this '
              '(m) is answered as the best found and logged as unreachable.', as_float(0.0)),
    ParamSpec('diagnostics_period', 1.0, 'Period of the /diagnostics status, s.',
              as_float(0.0, low_open=True)),
]


# s: how often the session drops poses no joint state bracketed and refines the time offset
_TICK_PERIOD = 0.5


def _run_into(future: Future, function) -> None:
    """Call function() and put its result, or its ArmTimeout, into `future`."""
    try:
        future.set_result(function())
    except ArmTimeout as exc:
        future.set_exception(exc)


class Learner(Node):
    """The learner node: messages in and out of one CalibrationSession."""

    def __init__(self, **kwargs):
        super().__init__(contract.LEARNER_NODE, **kwargs)
        self.params = p = declare_parameters(self, SPECS)
        self.joints = JointMap(p['joint_names'])
        log = self.get_logger()
        self.rejections = Rejections(lambda text: log.warning(text, throttle_duration_sec=1.0))
        self.sample_pub = self.create_publisher(PoseStamped, contract.SAMPLE_PREDICTION,
                                                qos.SAMPLES)
        self.session = CalibrationSession(SessionConfig.from_params(p), self.rejections,
                                          info=log.info, warn=log.warning,
                                          sample_prediction=self._publish_sample_prediction)
        self.predicted_pub = self.create_publisher(PoseStamped, contract.PREDICTED_POSE,
                                                   qos.SAMPLES)
        command = command_publisher(self, p['joint_names'], p['command_type'],
                                    p['command_speed'])
        self._command = lambda target: command(target, self.session.last_q)
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              qos.DIAGNOSTICS)
        self.ik_pub = self.create_publisher(JointState, contract.IK_SOLUTION, qos.QUERY)
        self.create_subscription(PoseStamped, contract.IK_GOAL, self._on_ik_goal, qos.QUERY)
        self.create_subscription(JointState, contract.JOINT_STATES, self._on_joints,
                                 qos.SAMPLE_SUBSCRIPTION)
        self.create_subscription(PoseStamped, contract.END_EFFECTOR_POSE, self._on_pose,
                                 qos.SAMPLE_SUBSCRIPTION)
        serve_fk_queries(self, self.joints, self.session.fk, p['base_frame'], self.rejections)
        # Reentrant: its pending coroutine must not hold the default (mutually exclusive)
        # group that the samples need, and a second call is answered (refused) at once.
        self.create_service(Trigger, contract.START_OFFLINE_PHASE, self._on_start_offline,
                            callback_group=ReentrantCallbackGroup())
        self.create_service(Trigger, contract.SAVE_MODEL, self._on_save)
        on_set_parameters(self, SPECS, self._apply)
        self.create_timer(p['diagnostics_period'], self._publish_status)
        self.create_timer(_TICK_PERIOD, lambda: self.session.tick(self._now()))
        decomp = self.session.decomp
        log.info(f'{decomp.kind} decomposition, chains of {decomp.sizes} joints, phase '
                 f'{self.session.phase}, mode {p["mode"]}')

    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_joints(self, msg: JointState) -> None:
        try:
            q = self.joints.select(msg.name, msg.position)
        except InvalidMessage as exc:
            self.rejections(contract.JOINT_STATES, exc)
            return
        if q is None:
            return                     # another device's joints (a gripper, a second arm)

        def publish(T: np.ndarray) -> None:
            out = PoseStamped(pose=pose_msgs_from_matrices(T)[0])
            out.header.stamp = msg.header.stamp
            out.header.frame_id = self.params['base_frame']
            self.predicted_pub.publish(out)

        listened = self.predicted_pub.get_subscription_count() > 0
        self.session.on_joint_state(stamp_ns(msg.header.stamp), q, self._now(),
                                    publish if listened else None)

    def _pose_of(self, msg: PoseStamped, what: str):
        """Return the checked (4, 4) pose of msg, or None (counted) when it is refused."""
        try:
            return check_pose(msg, self.params['base_frame'],
                              self.params['quaternion_tolerance'])
        except InvalidMessage as exc:
            self.rejections(what, exc)
            return None

    def _on_pose(self, msg: PoseStamped) -> None:
        T = self._pose_of(msg, contract.END_EFFECTOR_POSE)
        if T is not None:
            self.session.on_pose(stamp_ns(msg.header.stamp), T, self._now())

    def _publish_sample_prediction(self, stamp: int, T: np.ndarray) -> None:
        out = PoseStamped(pose=pose_msgs_from_matrices(T[None])[0])
        out.header.stamp = stamp_from_ns(stamp)
        out.header.frame_id = self.params['base_frame']
        self.sample_pub.publish(out)

    async def _on_start_offline(self, request, response):
        """
        Run Algorithms 1-2 in a worker thread and answer when it is done.

        The callback is a coroutine: while it awaits the worker, the single-threaded
        executor goes on delivering the samples the worker waits for, and answers (refuses)
        a second call at once.  (A MultiThreadedExecutor would do the same at ~10x the CPU
        per message in rclpy.)
        """
        phase = self.session.begin_offline_phase(self._command)
        if phase is None:
            response.success, response.message = False, 'offline phase already running'
            return response
        self.get_logger().info('offline phase started')
        done = Future()
        threading.Thread(target=_run_into, args=(done, phase.run), daemon=True).start()
        try:
            report = await done
        except ArmTimeout as exc:
            response.success, response.message = self.session.end_offline_phase(None, exc)
            self.get_logger().error(response.message)
            return response
        response.success, response.message = self.session.end_offline_phase(report)
        self.get_logger().info(f'offline phase done: {response.message}')
        return response

    def _on_save(self, request, response):
        response.success, response.message = self.session.save_model()
        return response

    def _on_ik_goal(self, msg: PoseStamped) -> None:
        """Solve IK on the learned model; answer with the same stamp."""
        T_goal = self._pose_of(msg, 'ik_goal')
        if T_goal is None:
            return
        result, unreachable = self.session.solve_ik(T_goal)
        answer = JointState(name=self.joints.names, position=result.q.tolist())
        answer.header.stamp = msg.header.stamp
        self.ik_pub.publish(answer)
        if unreachable:
            self.get_logger().warning(f'ik_goal unreachable on the learned model: '
                                      f'{unreachable}', throttle_duration_sec=1.0)

    def _apply(self, changes):
        config = self.session.config
        try:
            self.session.set_learning(changes.get('mode', config.mode),
                                      changes.get('learning_rate', config.learning_rate))
        except ConfigError as exc:
            return str(exc)
        self.params.update(changes)
        self.get_logger().info(f'now {changes}')
        return None

    def _publish_status(self) -> None:
        status = self.session.status(self._now())
        msg = DiagnosticArray(status=[make_status(
            contract.status_name(self.get_name(), contract.STATUS_LEARNER),
            OK if status.trained and not status.warning else WARN, status.message,
            status.values)])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)


def main(args=None) -> int:
    """Run the learner; exit status 1 when it cannot start (bad parameter or model file)."""
    return run_node(Learner, contract.LEARNER_NODE, args)


if __name__ == '__main__':
    sys.exit(main())
