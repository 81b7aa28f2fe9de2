"""
learner: learns the forward kinematics from joint_states + end_effector_pose only.

It knows joint names and ranges (from the robot description, ros/description.py: the
session is built, and the node serves the graph, once it is known), never the DH
parameters. Its joints are taken by name from any joint_states message (others ignored);
each pose is paired with the joints interpolated at its capture time and learned online in
`mode` (Algorithm 3 or its N2-only / N1-only restrictions, or not at all when `frozen`),
its prediction before the update published on `~/sample_prediction`; joint states are
answered on `~/predicted_pose` (when behind, those of a drained batch published shortly
before its newest: ros/drain.py, calibration/shedding.py).  `~/start_offline_phase` runs the
learner type's offline recipe through a CommandedArm that commands `joint_command` or
`joint_trajectory` (command_type) and waits for settled observations; online learning
pauses meanwhile, and the new model replaces the old one only when the phase succeeds.  All
of that is the ROS-free calibration.session.CalibrationSession: this node converts messages
and wires callbacks.
"""

import sys

import threading

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from .. import contract
from ..calibration.config import ConfigError, SessionConfig
from ..calibration.description import CalibrationChain
from ..calibration.offline_phase import ArmTimeout
from ..calibration.session import CalibrationSession
from ..calibration.validation import check_pose, InvalidMessage, JointMap, Rejections
from ..core.psom import coarse_chains
from ..ros import qos
from ..ros.awaited_service import AwaitedService
from ..ros.commands import command_publisher
from ..ros.conversions import stamp_ns
from ..ros.description import DescriptionFollower
from ..ros.diagnostics import make_status, OK, WARN
from ..ros.drain import drain
from ..ros.fk_query import serve_fk_queries
from ..ros.joint_state_cdr import JointStateCdr
from ..ros.learner_params import SPECS
from ..ros.params import declare_parameters, on_set_parameters
from ..ros.pose_cdr import PoseStampedCdr
from ..ros.spin import freeze_heap, run_in_thread, run_node

__all__ = ['Learner', 'SPECS', 'main']


# s: how often the session drops poses no joint state bracketed and refines the time offset
_TICK_PERIOD = 0.5


class Learner(Node):
    """The learner node: messages in and out of one CalibrationSession."""

    def __init__(self, **kwargs):
        super().__init__(contract.LEARNER_NODE, **kwargs)
        self.params = p = declare_parameters(self, SPECS)
        self.rejections = Rejections()
        self.session = None
        # The offline phase's service runs on a thread of its own (ros/awaited_service.py):
        # it begins and ends the phase holding this lock, every callback here holds it too.
        self._lock = threading.Lock()
        self._offline_service = None
        on_set_parameters(self, SPECS, self._locked(self._apply))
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
        self.create_subscription(PoseStamped, contract.IK_GOAL, self._locked(self._on_ik_goal),
                                 qos.QUERY)
        # Joint states as CDR bytes (ros/joint_state_cdr.py): no message object per state.
        self._joint_cdr = JointStateCdr()
        self.joint_sub = self.create_subscription(JointState, contract.JOINT_STATES,
                                                  self._locked(self._on_joints),
                                                  qos.SAMPLE_SUBSCRIPTION, raw=True)
        self.pose_sub = self.create_subscription(PoseStamped, contract.END_EFFECTOR_POSE,
                                                 self._locked(self._on_pose),
                                                 qos.SAMPLE_SUBSCRIPTION)
        serve_fk_queries(self, self.joints, self._locked(self.session.fk), p['base_frame'],
                         self.rejections)
        self._offline_service = AwaitedService(self, Trigger, contract.START_OFFLINE_PHASE,
                                               self._on_start_offline)
        self.create_service(Trigger, contract.SAVE_MODEL, self._locked(self._on_save))
        self.create_timer(p['diagnostics_period'], self._locked(self._publish_status))
        self.create_timer(_TICK_PERIOD, self._locked(lambda: self.session.tick(self._now())))
        decomp = self.session.decomp
        log.info(f'{decomp.kind} decomposition, chains of {decomp.sizes} joints, phase '
                 f'{self.session.phase}, mode {p["mode"]}')
        for j, misfit in coarse_chains(decomp.chains):
            log.warning(f'chain {j + 1}: its PSOM nodes interpolate cos and sin of a '
                        f'revolute joint up to {misfit:.2g} off (of 1) on the joint ranges, so '
                        f'the model is off by about that share of the reach of each link: use '
                        f'more nodes per joint, narrower ranges or the trig learner')
        freeze_heap()

    def _locked(self, callback):
        """Return `callback` run holding the session lock."""
        def run(*args):
            with self._lock:
                return callback(*args)
        return run

    def destroy_node(self) -> None:
        """Stop the offline phase's service thread first (it shares this node's context)."""
        if self._offline_service is not None:
            self._offline_service.destroy()
        if self.session is not None:
            self.session.close()
        super().destroy_node()

    def _now(self) -> int:
        return self._clock.now().nanoseconds

    def _on_joints(self, data: bytes) -> None:
        """Take this joint state and every one waiting (drained): the newest are answered."""
        batch, published = [], []
        for raw, sent in drain(self.joint_sub, data):
            try:
                stamp, names, positions = self._joint_cdr.read(raw)
                q = self.joints.select(names, positions)
            except InvalidMessage as exc:
                self.rejections(contract.JOINT_STATES, exc)
                continue
            if q is not None:          # else another device's joints (a gripper, an arm)
                batch.append((stamp, q))
                published.append(sent)
        listened = self.predicted_pub.get_subscription_count() > 0
        self.session.on_joint_states(batch, self._now(), (lambda stamp, T: self._publish_pose(
            self.predicted_pub, stamp, T[0])) if listened else None, published)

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
        for m, _ in drain(self.pose_sub, msg):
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

        A coroutine on the service's own thread: while it awaits the worker, the node's
        executor goes on delivering the samples the worker waits for, and a second call
        is refused at once.
        """
        with self._lock:
            phase = self.session.begin_offline_phase(self._command)
        if phase is None:
            response.success, response.message = False, 'offline phase already running'
            return response
        self.get_logger().info('offline phase started')
        try:
            report = await run_in_thread(phase.run, ArmTimeout)
        except ArmTimeout as exc:
            with self._lock:
                response.success, response.message = self.session.end_offline_phase(None, exc)
            self.get_logger().error(response.message)
            return response
        with self._lock:
            response.success, response.message = self.session.end_offline_phase(report)
        freeze_heap()                   # the new model lives as long as the node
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
