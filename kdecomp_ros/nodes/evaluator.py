"""
evaluator: measures the learned model on a fixed test set and online.

Every `period` seconds it sends the same test configurations to `ground_truth_query` and
`model_query` (the fk_query protocol of kdecomp_ros.ros.fk_query) and publishes a status
`<node name>: test set` on /diagnostics with the errors of the model's answer against the
ground truth (core.metrics).  A round whose answers are not both in by the next tick is
reported STALE.  With `test_set_bag`, test configurations and ground truth come from a
recorded bag (paired by time, as the learner pairs them) and only the model is asked.  It
also pairs `learner/sample_prediction` (the learner's prediction of each pair it uses,
before learning it, with the pose's stamp) with `end_effector_pose` by equal stamps and
reports the prequential error over the last `online_window` pairs as `<node name>:
online`.  The joints and the workspace the test set is drawn from come from the robot
description (ros/description.py); the test set is built, and the evaluation starts, once it
is known.
"""

from collections import deque
import sys

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped
import numpy as np
from rclpy.node import Node
from rclpy.serialization import serialize_message
from trajectory_msgs.msg import JointTrajectory

from .. import contract
from ..calibration.bag_test_set import read_test_set
from ..calibration.config import pairing_config
from ..calibration.description import CalibrationChain
from ..calibration.stamp_sync import StampSync
from ..calibration.validation import check_pose, InvalidMessage, Rejections
from ..core.metrics import summarize
from ..ros import qos
from ..ros.cdr import CDR_LE
from ..ros.conversions import matrices_from_pose_values, stamp_from_ns, stamp_ns
from ..ros.description import DescriptionFollower
from ..ros.diagnostics import error_level, level_name, make_status, STALE
from ..ros.fk_cdr import FkCdr, restamped
from ..ros.fk_query import answer_topic, query_msg
from ..ros.params import as_float, as_int, as_str, declare_parameters, ParameterError, ParamSpec
from ..ros.spin import EXECUTOR_SPEC, run_node
from ..ros.stream_params import joint_specs, stream_specs

__all__ = ['Evaluator', 'SPECS', 'main']

SPECS = [
    ParamSpec('test_size', 1000, 'Number of uniform random test configurations.', as_int(1)),
    ParamSpec('seed', 0, 'Seed of the test set.', as_int(0)),
    ParamSpec('ground_truth_query', 'sim_arm/fk_query', 'fk_query topic of the ground truth; '
              'answers are read from its sibling fk_answer.', as_str()),
    ParamSpec('model_query', 'learner/fk_query', 'fk_query topic of the learned model; '
              'answers are read from its sibling fk_answer.', as_str()),
    ParamSpec('period', 1.0, 'Seconds between test-set evaluations.',
              as_float(0.0, low_open=True)),
    *joint_specs(' of the test set'),
    ParamSpec('test_set_bag', '', 'rosbag2 directory whose joint_states/end_effector_pose '
              'pairs are the test set and ground truth; empty: random test set and '
              'ground_truth_query.', as_str()),
    ParamSpec('online_window', 200, 'Pairs of the online (prequential) error window.',
              as_int(1)),
    ParamSpec('warn_mm', 1.0, 'Mean position error from which the level is WARN, mm.',
              as_float(0.0)),
    ParamSpec('error_mm', 10.0, 'Mean position error from which the level is ERROR, mm.',
              as_float(0.0)),
    ParamSpec('warn_deg', 1.0, 'Mean orientation error from which the level is WARN, deg.',
              as_float(0.0)),
    ParamSpec('error_deg', 5.0, 'Mean orientation error from which the level is ERROR, deg.',
              as_float(0.0)),
    *stream_specs('test_set_bag joint_states / end_effector_pose pair',
                  'Expected frame_id of end_effector_pose and of the bag poses.'),
    EXECUTOR_SPEC,
]

# The prequential pairs: the learner's prediction (stream 0) and the observation (stream 1).
_ONLINE_STREAMS = (contract.LEARNER_SAMPLE_PREDICTION, contract.END_EFFECTOR_POSE)


class Evaluator(Node):
    """The evaluator node."""

    def __init__(self, **kwargs):
        super().__init__(contract.EVALUATOR_NODE, **kwargs)
        self.params = p = declare_parameters(self, SPECS)
        if p['warn_mm'] > p['error_mm'] or p['warn_deg'] > p['error_deg']:
            raise ParameterError('parameters warn_*/error_*: warn thresholds must not exceed '
                                 'error thresholds')
        self.truth = None
        self._cdr = FkCdr('')          # reads answers in any frame
        self.answers = {}
        self.round_stamp = None
        self.last_stamp = 0
        self.rejections = Rejections()
        self.online = deque(maxlen=p['online_window'])
        # The learner's sample predictions carry their pose's stamp: pairs by equal stamps.
        self.sync = StampSync(0, int(p['max_future_stamp'] * 1e9),
                              jump_ns=int(p['clock_jump_threshold'] * 1e9))
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              qos.DIAGNOSTICS)
        for stream, topic in enumerate(_ONLINE_STREAMS):
            self.create_subscription(PoseStamped, topic,
                                     lambda msg, s=stream: self._on_online(s, msg),
                                     qos.SAMPLE_SUBSCRIPTION)
        self.description = DescriptionFollower(self, p, None, self._start)

    def _start(self, chain: CalibrationChain) -> None:
        """Build the test set in the chain's workspace (or read its bag), then evaluate."""
        p = self.params
        self.joint_names = chain.joint_names
        if p['test_set_bag']:
            self.q_test, self.truth, skipped = read_test_set(
                p['test_set_bag'], chain.joint_names, p['base_frame'],
                p['quaternion_tolerance'],
                pairing_config(chain.joint_params(p), len(chain.joint_names)))
            self.get_logger().info(f'test set of {len(self.q_test)} pairs from '
                                   f'{p["test_set_bag"]} (skipped {skipped or "none"})')
        else:
            rng = np.random.default_rng(p['seed'])
            self.q_test = rng.uniform(chain.lower, chain.upper,
                                      size=(p['test_size'], len(chain.joint_names)))
        self.sources = {'model': p['model_query']}
        if self.truth is None:
            self.sources['truth'] = p['ground_truth_query']
        # The same test set every round: serialised once, restamped (ros/fk_cdr.py).
        self._query = serialize_message(query_msg(self.joint_names, self.q_test, Time()))
        self._bytes = self._cdr.verified and self._query[:4] == CDR_LE
        self.query_pubs = {}
        for key, topic in self.sources.items():
            self.query_pubs[key] = self.create_publisher(JointTrajectory, topic, qos.QUERY)
            self.create_subscription(PoseArray, answer_topic(topic),
                                     lambda data, key=key: self._on_answer(key, data),
                                     qos.QUERY, raw=True)
        self.create_timer(p['period'], self._tick)

    def _status_name(self, what: str) -> str:
        return contract.status_name(self.get_name(), what, self.get_namespace())

    def _thresholds(self):
        p = self.params
        return p['warn_mm'], p['error_mm'], p['warn_deg'], p['error_deg']

    def _publish(self, status) -> None:
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)

    def _tick(self) -> None:
        if self.round_stamp is not None:
            missing = [self.sources[k] for k in self.sources if k not in self.answers]
            self._publish(make_status(self._status_name(contract.STATUS_TEST_SET), STALE,
                                      f'no answer from {", ".join(missing)} within '
                                      f'{self.params["period"]:g} s', {contract.N_TEST: 0}))
        self._publish_online()
        # A stamp unique per request, so late answers to an old round are recognised.
        self.round_stamp = max(self.get_clock().now().nanoseconds, self.last_stamp + 1)
        self.last_stamp = self.round_stamp
        self.answers = {}
        stamp = stamp_from_ns(self.round_stamp)
        query = (restamped(self._query, (stamp.sec, stamp.nanosec)) if self._bytes
                 else query_msg(self.joint_names, self.q_test, stamp))
        for pub in self.query_pubs.values():
            pub.publish(query)

    def _on_answer(self, key: str, data: bytes) -> None:
        try:
            stamp, positions, quaternions = self._cdr.read_answer(data)
        except InvalidMessage as exc:
            self.rejections(contract.FK_ANSWER, exc)
            return
        if self.round_stamp is None or stamp != self.round_stamp:
            return                     # an answer to an old round or to someone else
        if len(positions) != len(self.q_test):
            self.rejections(contract.FK_ANSWER, InvalidMessage(
                'answer_length', f'{self.sources[key]}: {len(positions)} poses for '
                f'{len(self.q_test)} queries'))
            return
        self.answers[key] = matrices_from_pose_values(positions, quaternions)
        if 'model' in self.answers and (self.truth is not None or 'truth' in self.answers):
            truth = self.truth if self.truth is not None else self.answers['truth']
            self.round_stamp = None
            self._publish(self._summary_status(contract.STATUS_TEST_SET, self.answers['model'],
                                               truth))

    def _summary_status(self, what: str, T_pred: np.ndarray, T_true: np.ndarray):
        with np.errstate(invalid='ignore'):
            summary = summarize(T_pred, T_true)
        level = error_level(summary, *self._thresholds())
        values = {k: summary[k] for k in contract.ERROR_KEYS}
        values[contract.N_TEST] = len(T_pred)
        values[contract.KEY_REJECTED] = self.rejections.total
        message = (f'{level_name(level)}: mean {summary["mean_mm"]:.3f} mm, '
                   f'{summary["mean_deg"]:.3f} deg')
        return make_status(self._status_name(what), level, message, values)

    def _publish_online(self) -> None:
        summary = self.rejections.summary()      # once per period, never per message
        if summary is not None:
            self.get_logger().warning(summary)
        if not self.online:
            self._publish(make_status(self._status_name(contract.STATUS_ONLINE), STALE,
                                      'no learner/sample_prediction + end_effector_pose pairs '
                                      'yet',
                                      {contract.N_TEST: 0,
                                       contract.KEY_REJECTED: self.rejections.total}))
            return
        pred, true = (np.stack(x) for x in zip(*self.online))
        self._publish(self._summary_status(contract.STATUS_ONLINE, pred, true))

    def _on_online(self, stream: int, msg: PoseStamped) -> None:
        what = _ONLINE_STREAMS[stream]
        try:
            T = check_pose(msg, self.params['base_frame'], self.params['quaternion_tolerance'])
            result = self.sync.add(stream, stamp_ns(msg.header.stamp), T,
                                   self.get_clock().now().nanoseconds)
        except InvalidMessage as exc:
            self.rejections(what, exc)
            return
        if result.pair is not None:
            self.online.append((result.pair.first, result.pair.second))


def main(args=None) -> int:
    """Run the evaluator; exit status 1 when it cannot start."""
    return run_node(Evaluator, contract.EVALUATOR_NODE, args)


if __name__ == '__main__':
    sys.exit(main())
