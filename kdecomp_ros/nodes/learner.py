"""
learner: learns the forward kinematics from joint_states + end_effector_pose only.

It knows joint names and ranges (from the robot description, ros/description.py: the
session is built, and the node serves the graph, once it is known), never the DH parameters.
Its joints are taken by name from any joint_states message (others ignored); each pose is
paired with the joints interpolated at its capture time and learned online in `mode`
(Algorithm 3 or its N2-only / N1-only restrictions, or not at all when `frozen`), its
prediction before the update published on `~/sample_prediction`; joint states are answered
on `~/predicted_pose` (when behind, the newest few of a drained batch: ros/drain.py,
calibration/shedding.py).  `~/start_offline_phase` runs the learner type's offline recipe
through a CommandedArm that commands `joint_command` or `joint_trajectory` (command_type)
and waits for settled observations; online learning pauses meanwhile, and the new model
replaces the old one only when the phase succeeds.  All of that is the ROS-free
calibration.session.CalibrationSession: this node converts messages and wires callbacks.
"""

import sys

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from .. import contract
from ..calibration.config import ConfigError, SessionConfig
from ..calibration.description import CalibrationChain
from ..calibration.offline_phase import ArmTimeout
from ..calibration.session import CalibrationSession
from ..calibration.validation import check_pose, InvalidMessage, JointMap, Rejections
from ..core.factory import LEARNER_TYPES
from ..core.training import MODES
from ..ros import qos
from ..ros.commands import command_publisher, OFFLINE_SPECS
from ..ros.conversions import stamp_ns
from ..ros.description import DescriptionFollower
from ..ros.diagnostics import make_status, OK, WARN
from ..ros.drain import drain, SHEDDING_SPECS
from ..ros.fk_query import serve_fk_queries
from ..ros.params import (as_bool, as_float, as_float_list, as_int, as_int_or_list, as_str,
                          declare_parameters, on_set_parameters, ParamSpec)
from ..ros.pose_cdr import PoseStampedCdr
from ..ros.spin import run_in_thread, run_node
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
    ParamSpec('joint_range_margin', 0.1, 'Joint states further than this outside the '
              'calibration workspace are refused (out_of_range), rad.', as_float(0.0)),
    ParamSpec('model_path', '', 'Model file (.npz): loaded at start when it exists, written by '
              '~/save_model; empty: none.', as_str()),
    *stream_specs('joint_states / end_effector_pose pair', 'Expected frame_id of '
                  'end_effector_pose; frame of predicted_pose and fk_answer.'),
    ParamSpec('estimate_time_offset', True, 'Refine pose_time_offset online against the '
              'model once trained; the estimate is used only once it is confident.', as_bool),
    *SHEDDING_SPECS,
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


class Learner(Node):
    """The learner node: messages in and out of one CalibrationSession."""

    def __init__(self, **kwargs):
        super().__init__(contract.LEARNER_NODE, **kwargs)
        self.params = p = declare_parameters(self, SPECS)
        self.rejections = Rejections()
        self.session = None
        on_set_parameters(self, SPECS, self._apply)
        self.description = DescriptionFollower(self, p, p['learner_type'], self._start)

    def _start(self, chain: CalibrationChain) -> None:
        """Build the session for the chain of the robot description; then serve the graph."""
        p, log = self.params, self.get_logger()
        self.joints = JointMap(chain.joint_names)
        self._answer = PoseStampedCdr(p['base_frame'])   # answers as CDR bytes, one pack
        self._clock = self.get_clock()
        sample_pub, self.predicted_pub = (
            self.create_publisher(PoseStamped, topic, qos.SAMPLES)
            for topic in (contract.SAMPLE_PREDICTION, contract.PREDICTED_POSE))
        self.session = CalibrationSession(
            SessionConfig.from_params(chain.joint_params(p)), self.rejections, info=log.info,
            warn=log.warning,
            sample_prediction=lambda stamp, T: self._publish_pose(sample_pub, stamp, T))
        command = command_publisher(self, chain.joint_names, p['command_type'],
                                    p['command_speed'])
        self._command = lambda target: command(target, self.session.last_q)
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              qos.DIAGNOSTICS)
        self.ik_pub = self.create_publisher(JointState, contract.IK_SOLUTION, qos.QUERY)
        self.create_subscription(PoseStamped, contract.IK_GOAL, self._on_ik_goal, qos.QUERY)
        self.joint_sub = self.create_subscription(JointState, contract.JOINT_STATES,
                                                  self._on_joints, qos.SAMPLE_SUBSCRIPTION)
        self.pose_sub = self.create_subscription(PoseStamped, contract.END_EFFECTOR_POSE,
                                                 self._on_pose, qos.SAMPLE_SUBSCRIPTION)
        serve_fk_queries(self, self.joints, self.session.fk, p['base_frame'], self.rejections)
        # Reentrant: its pending coroutine must not hold the default (mutually exclusive)
        # group that the samples need, and a second call is answered (refused) at once.
        self.create_service(Trigger, contract.START_OFFLINE_PHASE, self._on_start_offline,
                            callback_group=ReentrantCallbackGroup())
        self.create_service(Trigger, contract.SAVE_MODEL, self._on_save)
        self.create_timer(p['diagnostics_period'], self._publish_status)
        self.create_timer(_TICK_PERIOD, lambda: self.session.tick(self._now()))
        decomp = self.session.decomp
        log.info(f'{decomp.kind} decomposition, chains of {decomp.sizes} joints, phase '
                 f'{self.session.phase}, mode {p["mode"]}')

    def _now(self) -> int:
        return self._clock.now().nanoseconds

    def _on_joints(self, msg: JointState) -> None:
        """Take this joint state and every one waiting (drained): the newest are answered."""
        batch = []
        for m in drain(self.joint_sub, msg):
            try:
                q = self.joints.select(m.name, m.position)
            except InvalidMessage as exc:
                self.rejections(contract.JOINT_STATES, exc)
                continue
            if q is not None:          # else another device's joints (a gripper, an arm)
                batch.append((stamp_ns(m.header.stamp), q))
        listened = self.predicted_pub.get_subscription_count() > 0
        self.session.on_joint_states(batch, self._now(), (lambda stamp, T: self._publish_pose(
            self.predicted_pub, stamp, T[0])) if listened else None)

    def _pose_of(self, msg: PoseStamped, what: str):
        """Return the checked (4, 4) pose of msg, or None (counted) when it is refused."""
        try:
            return check_pose(msg, self.params['base_frame'],
                              self.params['quaternion_tolerance'])
        except InvalidMessage as exc:
            self.rejections(what, exc)
            return None

    def _on_pose(self, msg: PoseStamped) -> None:
        """Take this pose and every one waiting (drained), then learn the pairs completed."""
        batch = []
        for m in drain(self.pose_sub, msg):
            T = self._pose_of(m, contract.END_EFFECTOR_POSE)
            if T is not None:
                batch.append((stamp_ns(m.header.stamp), T))
        self.session.on_poses(batch, self._now())

    def _publish_pose(self, publisher, stamp: int, T: np.ndarray) -> None:
        """Publish the model pose T (4, 4) for the sample stamped `stamp` (ns)."""
        publisher.publish(self._answer.encode(stamp, T))

    async def _on_start_offline(self, request, response):
        """
        Run Algorithms 1-2 in a worker thread and answer when it is done.

        A coroutine: while it awaits the worker, the single-threaded executor goes on
        delivering the samples the worker waits for, and refuses a second call at once.
        """
        phase = self.session.begin_offline_phase(self._command)
        if phase is None:
            response.success, response.message = False, 'offline phase already running'
            return response
        self.get_logger().info('offline phase started')
        try:
            report = await run_in_thread(phase.run, ArmTimeout)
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
        if self.session is None:
            return 'waiting for the robot description: nothing to change yet'
        try:
            self.session.set_learning(changes.get('mode'), changes.get('learning_rate'))
        except ConfigError as exc:
            return str(exc)
        self.params.update(changes)
        self.get_logger().info(f'now {changes}')
        return None

    def _publish_status(self) -> None:
        summary = self.rejections.summary()      # once per period, never per message
        if summary is not None:
            self.get_logger().warning(summary)
        status = self.session.status(self._now())
        msg = DiagnosticArray(status=[make_status(
            contract.status_name(self.get_name(), contract.STATUS_LEARNER,
                                 self.get_namespace()),
            OK if status.trained and not status.warning else WARN, status.message,
            status.values)])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)


def main(args=None) -> int:
    """Run the learner; exit status 1 when it cannot start (bad parameter or model file)."""
    return run_node(Learner, contract.LEARNER_NODE, args)


if __name__ == '__main__':
    sys.exit(main())
