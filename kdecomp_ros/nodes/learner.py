"""
learner: learns the forward kinematics from joint_states + end_effector_pose only.

It knows joint names and ranges, never the DH parameters.  Pairs of the two streams, matched
by stamp, are learned online in `mode` (Algorithm 3 or its N2-only / N1-only restrictions,
or not at all when `frozen`); every joint state is first answered on `~/predicted_pose`
with the model as it was before learning from it.  `~/start_offline_phase` runs Algorithms
1-2 (core.training.fit_offline) through a RosArm that commands `joint_command` and waits
for settled observations; online learning pauses meanwhile, and the new model replaces the
old one only when the phase succeeds.
"""

from pathlib import Path
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped
import numpy as np
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ..core.decomposition import compose
from ..core.factory import LEARNER_TYPES, make_decomposition
from ..core.ik import solve_ik
from ..core.model_io import load_model, ModelFileError, save_model
from ..core.se3 import identity
from ..core.training import fit_offline, learn_sample, MODES
from ..ros import qos
from ..ros.conversions import pose_msgs_from_matrices, stamp_ns
from ..ros.diagnostics import make_status, OK, WARN
from ..ros.fk_query import answer_msg, parse_query
from ..ros.params import (as_float, as_float_list, as_int, as_int_or_list, as_str,
                          as_str_list, declare_parameters, on_set_parameters, ParameterError,
                          ParamSpec)
from ..ros.ros_arm import ArmTimeout, RosArm
from ..ros.spin import run_node
from ..ros.sync import StampSync
from ..ros.validation import check_pose, check_range, InvalidMessage, JointMap

__all__ = ['Learner', 'SPECS', 'main']

_QUARTER = float(np.pi / 4)
PAPER5_JOINTS = ['j1', 'j2', 'j3', 'j4', 'j5']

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
    ParamSpec('joint_names', PAPER5_JOINTS, 'Joint names, base to tip.', as_str_list()),
    ParamSpec('joint_lower', [-_QUARTER] * 5, 'Lower joint limits, rad.', as_float_list()),
    ParamSpec('joint_upper', [_QUARTER] * 5, 'Upper joint limits, rad.', as_float_list()),
    ParamSpec('joint_range_margin', 0.1, 'Joint states further than this outside '
              'joint_lower/joint_upper are refused (out_of_range), rad.', as_float(0.0)),
    ParamSpec('model_path', '', 'Model file (.npz): loaded at start when it exists, written by '
              '~/save_model; empty: none.', as_str()),
    ParamSpec('sync_tolerance', 0.0001, 'Largest stamp difference of a joint_states / '
              'end_effector_pose pair, s.', as_float(0.0)),
    ParamSpec('max_future_stamp', 1.0, 'Stamps further ahead of the node clock are refused, s.',
              as_float(0.0)),
    ParamSpec('clock_jump_threshold', 1.0, 'A stamp this much before the last one of its '
              'stream is a clock restart (new epoch, no pair across it), not an '
              'out-of-order message, s; 0: refuse every backward stamp.', as_float(0.0)),
    ParamSpec('base_frame', 'base', 'Expected frame_id of end_effector_pose; frame of '
              'predicted_pose and fk_answer.', as_str()),
    ParamSpec('quaternion_tolerance', 0.001, 'Largest | |quaternion| - 1 | accepted.',
              as_float(0.0)),
    ParamSpec('settle_tolerance', 0.0001, 'Offline phase: largest joint deviation from the '
              'commanded target of an observation that counts, rad.', as_float(0.0)),
    ParamSpec('settle_timeout', 5.0, 'Offline phase: longest wait for a settled observation '
              'of one target, s.', as_float(0.0, low_open=True)),
    ParamSpec('ik_restarts', 8, 'IK on ~/ik_goal: damped-least-squares restarts (the first '
              'from the newest joint state).', as_int(1)),
    ParamSpec('ik_orientation_weight', 0.5, 'IK: weight of the orientation error, m/rad (0: '
              'position only).', as_float(0.0)),
    ParamSpec('ik_tolerance', 1e-4, 'IK: a solution whose model position residual exceeds this '
              '(m) is answered as the best found and logged as unreachable.', as_float(0.0)),
    ParamSpec('diagnostics_period', 1.0, 'Period of the /diagnostics status, s.',
              as_float(0.0, low_open=True)),
]


def _run_into(future: Future, function, *args) -> None:
    """Call function(*args) and put its result, or its ArmTimeout, into `future`."""
    try:
        future.set_result(function(*args))
    except ArmTimeout as exc:
        future.set_exception(exc)


class Learner(Node):
    """The learner node: one decomposition, learned offline and online."""

    def __init__(self, **kwargs):
        super().__init__('learner', **kwargs)
        self.params = declare_parameters(self, SPECS)
        p = self.params
        self.joints = JointMap(p['joint_names'])
        self._decomp = self._new_decomposition()       # checks the parameters together
        self._check_mode(p['mode'], p['learning_rate'])
        self._trained = False
        self._load_model()
        self._phase = 'online' if self._trained else 'idle'
        self._arm = None
        self.sync = StampSync(int(p['sync_tolerance'] * 1e9), int(p['max_future_stamp'] * 1e9),
                              jump_ns=int(p['clock_jump_threshold'] * 1e9))
        self.learned = 0
        # Chain outputs of the newest prediction, reused when its pair is learned (if the
        # model has not changed since): (stamp, model version, outputs).
        self._version = 0
        self._prediction = (None, -1, None)
        self.predictions = 0
        self.rejected = {}
        self._learned_at_last_status = (0, time.monotonic())

        self.predicted_pub = self.create_publisher(PoseStamped, '~/predicted_pose', qos.SAMPLES)
        self.command_pub = self.create_publisher(JointState, 'joint_command', qos.COMMAND)
        self.answer_pub = self.create_publisher(PoseArray, '~/fk_answer', qos.QUERY)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
        self.ik_pub = self.create_publisher(JointState, '~/ik_solution', qos.QUERY)
        self.create_subscription(PoseStamped, '~/ik_goal', self._on_ik_goal, qos.QUERY)
        self._last_q = None
        self.create_subscription(JointState, 'joint_states', self._on_joints, qos.SAMPLES)
        self.create_subscription(PoseStamped, 'end_effector_pose', self._on_pose, qos.SAMPLES)
        self.create_subscription(JointTrajectory, '~/fk_query', self._on_query, qos.QUERY)
        # Reentrant: its pending coroutine must not hold the default (mutually exclusive)
        # group that the samples need, and a second call is answered (refused) at once.
        self.create_service(Trigger, '~/start_offline_phase', self._on_start_offline,
                            callback_group=ReentrantCallbackGroup())
        self.create_service(Trigger, '~/save_model', self._on_save)
        on_set_parameters(self, SPECS, self._apply)
        self.create_timer(p['diagnostics_period'], self._publish_status)
        self.get_logger().info(f'{self._decomp.kind} decomposition, chains of '
                               f'{self._decomp.sizes} joints, phase {self._phase}, mode '
                               f'{p["mode"]}')

    # -- model ---------------------------------------------------------------------------

    def _new_decomposition(self):
        """Build an untrained decomposition from the parameters; ParameterError if they clash."""
        p = self.params
        n = len(p['joint_names'])
        for key in ('joint_lower', 'joint_upper'):
            if len(p[key]) != n:
                raise ParameterError(f'parameter {key}: needs {n} values (one per joint), '
                                     f'got {len(p[key])}')
        lower, upper = np.array(p['joint_lower']), np.array(p['joint_upper'])
        if np.any(lower >= upper):
            raise ParameterError('parameters joint_lower/joint_upper: every lower limit must '
                                 'be below its upper limit')
        reference = np.array(p['reference']) if p['reference'] else None
        if reference is not None and (len(reference) != n or np.any(reference < lower)
                                      or np.any(reference > upper)):
            raise ParameterError(f'parameter reference: needs {n} values inside the joint '
                                 'ranges')
        try:
            return make_decomposition(p['learner_type'], p['joint_names'], lower, upper,
                                      p['grid'], chains=p['chains'], spacing=p['node_spacing'],
                                      reference=reference)
        except ValueError as exc:
            raise ParameterError(f'parameters chains/grid: {exc}') from None

    def _check_mode(self, mode, rates) -> None:
        """Raise ParameterError unless the learner can learn online in `mode` with `rates`."""
        if mode != 'frozen' and not all(c.supports_online for c in self._decomp.chains):
            raise ParameterError(f'parameter mode: learner_type {self._decomp.kind} learns '
                                 'offline only; use mode frozen')
        if rates and len(rates) != self._decomp.d:
            raise ParameterError(f'parameter learning_rate: needs {self._decomp.d} values (one '
                                 f'per chain) or none, got {len(rates)}')

    def _load_model(self) -> None:
        """Load `model_path` when it exists; any mismatch is fatal, never a silent restart."""
        path = self.params['model_path']
        if not path or not Path(path).exists():
            if path:
                self.get_logger().info(f'no model at {path} yet: starting untrained')
            return
        try:
            decomp = load_model(path)
        except FileNotFoundError:
            raise ModelFileError(f'{path}: vanished while loading') from None
        want = self._decomp
        problems = []
        if decomp.kind != want.kind:
            problems.append(f'learner type {decomp.kind}, not {want.kind}')
        if decomp.joint_names != want.joint_names:
            problems.append(f'joints {decomp.joint_names}, not {want.joint_names}')
        elif not (np.allclose(decomp.lower, want.lower) and np.allclose(decomp.upper, want.upper)):
            problems.append('other joint ranges')
        if decomp.d != want.d:
            problems.append(f'{decomp.d} chains, not {want.d}')
        if problems:
            raise ModelFileError(f'{path}: model does not match the parameters: '
                                 + '; '.join(problems))
        self._decomp = decomp
        self._trained = True
        self.get_logger().info(f'loaded model {path}')

    def _predict(self, q: np.ndarray) -> np.ndarray:
        """Model poses (N, 4, 4); an untrained offline-only learner answers identities."""
        try:
            return self._decomp.predict(q)
        except RuntimeError:
            if self._trained:
                raise
            return identity(len(q))

    def _predict_joint_state(self, stamp: int, q: np.ndarray) -> np.ndarray:
        """Predict one joint state (1, 4, 4), keeping the chain outputs for learning."""
        if not self._trained:
            return self._predict(q[None])
        outputs = self._decomp.chain_outputs(q[None])
        self._prediction = (stamp, self._version, [o[0] for o in outputs])
        return compose(outputs)

    # -- samples -------------------------------------------------------------------------

    def _reject(self, what: str, exc: InvalidMessage) -> None:
        self.rejected[exc.reason] = self.rejected.get(exc.reason, 0) + 1
        self.get_logger().warning(f'ignored {what} ({exc.detail}); {exc.reason}: '
                                  f'{self.rejected[exc.reason]} so far',
                                  throttle_duration_sec=1.0)

    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_joints(self, msg: JointState) -> None:
        stamp, now = stamp_ns(msg.header.stamp), self._now()
        try:
            q = self.joints.joint_state(msg)
            check_range(q, self._decomp.lower, self._decomp.upper,
                        self.params['joint_range_margin'])
            self.sync.check_stamp(0, stamp, now)
        except InvalidMessage as exc:
            self._reject('joint_states', exc)
            return
        self._last_q = q
        out = PoseStamped(pose=pose_msgs_from_matrices(self._predict_joint_state(stamp, q))[0])
        out.header.stamp = msg.header.stamp
        out.header.frame_id = self.params['base_frame']
        self.predicted_pub.publish(out)
        self.predictions += 1
        self._add(0, stamp, q, now)

    def _on_pose(self, msg: PoseStamped) -> None:
        stamp, now = stamp_ns(msg.header.stamp), self._now()
        try:
            T = check_pose(msg, self.params['base_frame'], self.params['quaternion_tolerance'])
        except InvalidMessage as exc:
            self._reject('end_effector_pose', exc)
            return
        self._add(1, stamp, T, now)

    def _add(self, stream: int, stamp: int, item, now: int) -> None:
        try:
            result = self.sync.add(stream, stamp, item, now)
        except InvalidMessage as exc:
            self._reject(('joint_states', 'end_effector_pose')[stream], exc)
            return
        if result.clock_jump:
            self.get_logger().warning(f'clock jumped back on '
                                      f'{("joint_states", "end_effector_pose")[stream]} (stamp '
                                      f'{stamp} ns): new epoch, no pair across it')
        for dropped_stream, dropped_stamp in result.dropped:
            self._reject('unpaired message', InvalidMessage(
                ('joint_state_without_pose', 'pose_without_joint_state')[dropped_stream],
                f'stamp {dropped_stamp} ns'))
        if result.pair is not None:
            self._learn(result.pair.stamp, result.pair.first, result.pair.second)

    def _learn(self, stamp: int, q: np.ndarray, T: np.ndarray) -> None:
        arm = self._arm
        if arm is not None:              # offline phase: observations go to the arm only
            arm.offer(q, T)
            return
        mode = self.params['mode']
        if mode == 'frozen' or self._phase != 'online':
            return
        cached_stamp, version, outputs = self._prediction
        if cached_stamp != stamp or version != self._version:
            outputs = None
        learn_sample(self._decomp, q, T, mode, self.params['learning_rate'] or None, outputs)
        self._version += 1
        self.learned += 1

    # -- services, queries, parameters ---------------------------------------------------

    def _publish_command(self, target: np.ndarray) -> None:
        msg = JointState(name=self.joints.names, position=np.asarray(target).tolist())
        msg.header.stamp = self.get_clock().now().to_msg()
        self.command_pub.publish(msg)

    async def _on_start_offline(self, request, response):
        """
        Run Algorithms 1-2 in a worker thread and answer when it is done.

        The callback is a coroutine: while it awaits the worker, the single-threaded
        executor goes on delivering the samples the worker waits for, and answers (refuses)
        a second call at once.  (A MultiThreadedExecutor would do the same at ~10x the CPU
        per message in rclpy.)
        """
        if self._arm is not None:
            response.success = False
            response.message = 'offline phase already running'
            return response
        p = self.params
        self._arm = RosArm(self._publish_command, p['settle_tolerance'],
                           p['settle_timeout'])
        previous, self._phase = self._phase, 'offline'
        self.get_logger().info('offline phase started')
        start = time.monotonic()
        decomp, arm = self._new_decomposition(), self._arm
        done = Future()
        threading.Thread(target=_run_into, args=(done, fit_offline, decomp, arm),
                         daemon=True).start()
        try:
            report = await done
        except ArmTimeout as exc:
            self._arm, self._phase = None, previous
            response.success = False
            response.message = (f'offline phase failed after {arm.samples} observations: '
                                f'{exc}')
            self.get_logger().error(response.message)
            return response
        seconds = time.monotonic() - start
        self._decomp = decomp
        self._trained = True
        self._version += 1
        self._arm, self._phase = None, 'online'
        response.success = True
        response.message = (f'samples per chain {report.samples_per_chain}, reference samples '
                            f'{report.reference_samples}, total {report.samples}, '
                            f'{seconds:.2f} s')
        self.get_logger().info(f'offline phase done: {response.message}')
        return response

    def _on_save(self, request, response):
        path = self.params['model_path']
        if not path:
            response.success, response.message = False, 'model_path is empty'
            return response
        try:
            save_model(path, self._decomp)
        except OSError as exc:
            response.success, response.message = False, f'cannot write {path}: {exc}'
            return response
        response.success, response.message = True, f'saved {path}'
        return response

    def _on_query(self, msg: JointTrajectory) -> None:
        try:
            q = parse_query(msg, self.joints)
        except InvalidMessage as exc:
            self._reject('fk_query', exc)
            return
        self.answer_pub.publish(answer_msg(msg, self._predict(q), self.params['base_frame']))

    def _on_ik_goal(self, msg: PoseStamped) -> None:
        """Solve IK on the learned model (eq. 12 Jacobian); answer with the same stamp."""
        try:
            T_goal = check_pose(msg, self.params['base_frame'],
                                self.params['quaternion_tolerance'])
        except InvalidMessage as exc:
            self._reject('ik_goal', exc)
            return
        p = self.params
        result = solve_ik(self._decomp, T_goal, self._decomp.lower, self._decomp.upper,
                          restarts=p['ik_restarts'], q0=self._last_q,
                          orientation_weight=p['ik_orientation_weight'],
                          position_tolerance=p['ik_tolerance'])
        answer = JointState(name=self.joints.names, position=result.q.tolist())
        answer.header.stamp = msg.header.stamp
        self.ik_pub.publish(answer)
        if result.position_residual_m > p['ik_tolerance']:
            self.get_logger().warning(
                f'ik_goal unreachable on the learned model: best residual '
                f'{result.position_residual_m * 1000:.3g} mm, '
                f'{np.degrees(result.orientation_residual_rad):.3g} deg',
                throttle_duration_sec=1.0)

    def _apply(self, changes):
        mode = changes.get('mode', self.params['mode'])
        rates = changes.get('learning_rate', self.params['learning_rate'])
        try:
            self._check_mode(mode, rates)
        except ParameterError as exc:
            return str(exc)
        self.params.update(changes)
        self.get_logger().info(f'now {changes}')
        return None

    def _publish_status(self) -> None:
        learned, since = self._learned_at_last_status
        now = time.monotonic()
        rate = (self.learned - learned) / max(now - since, 1e-9)
        self._learned_at_last_status = (self.learned, now)
        values = {'mode': self.params['mode'], 'phase': self._phase,
                  'learner_type': self._decomp.kind, 'chains': self._decomp.d,
                  'samples_learned': self.learned, 'predictions': self.predictions,
                  'samples_rejected': sum(self.rejected.values()), 'rate_hz': rate,
                  'clock_jumps': self.sync.jumps}
        values.update({f'rejected_{k}': v for k, v in sorted(self.rejected.items())})
        if not self._trained:
            level, message = WARN, 'untrained: call ~/start_offline_phase or set model_path'
        else:
            level, message = OK, f'{self._phase}, mode {self.params["mode"]}'
        msg = DiagnosticArray(status=[make_status(f'{self.get_name()}: learner', level, message,
                                                  values)])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)


def main(args=None) -> int:
    """Run the learner; exit status 1 when it cannot start (bad parameter or model file)."""
    return run_node(Learner, 'learner', args)


if __name__ == '__main__':
    sys.exit(main())
