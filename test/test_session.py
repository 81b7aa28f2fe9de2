"""The calibration session without rclpy: pairing, learning, offline phase, model files."""

import threading

from kdecomp_ros import contract
from kdecomp_ros.calibration.config import ConfigError, SessionConfig
from kdecomp_ros.calibration.offline_phase import ArmTimeout
from kdecomp_ros.calibration.session import CalibrationSession, LEARN_PER_BATCH
from kdecomp_ros.calibration.shedding import LearnRate, publication_times
from kdecomp_ros.calibration.validation import Rejections
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.metrics import pose_errors
from kdecomp_ros.core.model_io import ModelFileError
from kdecomp_ros.core.online import OnlineLearner
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.se3 import identity
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.experiments.motion import Motion, motion_stream
from kdecomp_ros.graph.motion import smooth_configuration
import numpy as np
import pytest

ROBOT = load_robot('paper5')
MS = 1_000_000                      # ns
TOOL = np.eye(4)
# A deformation: 1 cm more tool, below the online guards' outlier floor (2 cm), so the
# first pair is learned at once (a larger one is a shift, learned after a short run).
TOOL[:3, 3] = [0.0, 0.0, 0.01]


def make_config(**changes) -> SessionConfig:
    values = {'joint_names': tuple(ROBOT.joint_names), 'joint_lower': tuple(ROBOT.lower),
              'joint_upper': tuple(ROBOT.upper), 'settle_time': 0.02, 'settle_poses': 3,
              # The feeder's arm is at each target at once: no joint speed limit, and its
              # stamps are exact (offset 0, given: not estimated, so no pair waits for it).
              'max_joint_speed': (1e6,), 'estimate_time_offset': False,
              # Its pairs come 1 ms apart: every one is learned (LearnRate is tested below).
              'max_learn_rate_hz': 0.0}
    values.update(changes)
    return SessionConfig(**values)


class Feeder:
    """Feeds a session with paired samples of a robot, stamps 1 ms apart."""

    def __init__(self, session: CalibrationSession, tool: np.ndarray = TOOL):
        self.session, self.tool, self.stamp = session, tool, 0
        self.published = []

    def joint_state(self, q: np.ndarray, stamp=None) -> int:
        self.stamp = self.stamp + MS if stamp is None else stamp
        self.session.on_joint_state(self.stamp, np.asarray(q, float), self.stamp,
                                    self.published.append)
        return self.stamp

    def pose(self, q: np.ndarray, stamp: int) -> None:
        self.session.on_pose(stamp, ROBOT.fk(np.asarray(q)[None])[0] @ self.tool, stamp)

    def pair(self, q: np.ndarray) -> None:
        self.pose(q, self.joint_state(q))

    def settle(self, q: np.ndarray, count: int = 25) -> None:
        """Report the arm at rest at q: `count` joint states and poses, 1 ms apart."""
        for _ in range(count):
            self.pair(q)


def train(session: CalibrationSession, stamp: int = 0) -> str:
    """Run the offline phase on the intact robot, the arm at each target at once."""
    feeder = Feeder(session, np.eye(4))
    feeder.stamp = stamp                # stamps go on after those the session has seen
    phase = session.begin_offline_phase(feeder.settle)
    assert session.phase == contract.PHASE_OFFLINE
    ok, message = session.end_offline_phase(phase.run())
    assert ok, message
    return message


@pytest.fixture(scope='module')
def model_file(tmp_path_factory):
    path = tmp_path_factory.mktemp('model') / 'model.npz'
    session = CalibrationSession(make_config(model_path=str(path)))     # no file yet
    train(session)
    assert session.save_model() == (True, f'saved {path}')
    return path


def trained(model_file, **changes) -> CalibrationSession:
    return CalibrationSession(make_config(model_path=str(model_file), **changes))


def test_offline_phase_gives_the_model_fit_offline_gives():
    session = CalibrationSession(make_config())
    assert session.phase == contract.PHASE_IDLE and not session.trained
    message = train(session)
    assert 'samples per chain [125, 25], reference samples 0, total 150' in message
    assert session.phase == contract.PHASE_ONLINE and session.trained
    direct = make_config().new_decomposition()
    fit_offline(direct, SimulatedArm(ROBOT))
    q = ROBOT.random_configurations(50, np.random.default_rng(0))
    # The settled window's mean pose is the pose (the arm at rest, no noise).
    np.testing.assert_allclose(session.fk(q), direct.predict(q), atol=1e-9)
    assert session.learned == 0          # observations of the phase are not learned online


def test_a_failing_offline_phase_keeps_the_old_state():
    session = CalibrationSession(make_config(settle_timeout=0.2))
    phase = session.begin_offline_phase(lambda target: None)      # an arm that never answers
    assert session.begin_offline_phase(lambda target: None) is None   # one at a time
    with pytest.raises(ArmTimeout) as info:
        phase.run()
    ok, message = session.end_offline_phase(None, info.value)
    assert not ok and 'no joint_states arrived' in message and '0 observations' in message
    assert 'no observation of configuration [' in message
    assert session.phase == contract.PHASE_IDLE and not session.trained
    assert session.begin_offline_phase(lambda target: None) is not None


def test_offline_phase_in_a_worker_thread_with_samples_from_another():
    """The node's plumbing: the phase runs in a thread, samples arrive on the caller's."""
    session = CalibrationSession(make_config())
    targets = []
    phase = session.begin_offline_phase(targets.append)
    result = {}
    worker = threading.Thread(target=lambda: result.update(report=phase.run()))
    worker.start()
    feeder = Feeder(session, np.eye(4))
    while worker.is_alive():
        if targets:
            feeder.settle(targets[-1], 1)     # the robot reports the newest command
        worker.join(0.0001)
    ok, _ = session.end_offline_phase(result['report'])
    assert ok and session.trained and result['report'].samples == 150


@pytest.mark.parametrize('mode, learning', [('concurrent', [0, 1]), ('n2_only', [1]),
                                            ('n1_only', [0]), ('frozen', [])])
def test_each_mode_learns_its_chains(model_file, mode, learning):
    session = trained(model_file, mode=mode)
    q = ROBOT.random_configurations(1, np.random.default_rng(1))[0]
    before = session.decomp.chain_outputs(q[None])
    Feeder(session).pair(q)
    after = session.decomp.chain_outputs(q[None])
    changed = [j for j in range(2) if not np.allclose(before[j], after[j], atol=1e-12)]
    assert changed == learning
    assert session.learned == (0 if mode == 'frozen' else 1)
    assert session.predictions == 1


def test_nothing_is_learned_before_training():
    session = CalibrationSession(make_config())
    Feeder(session).pair(np.zeros(5))
    assert session.learned == 0 and session.predictions == 1


def test_each_pair_is_predicted_before_it_is_learned(model_file):
    predictions = []
    session = CalibrationSession(make_config(model_path=str(model_file)),
                                 sample_prediction=lambda *x: predictions.append(x))
    reference = trained(model_file).decomp
    q = ROBOT.random_configurations(1, np.random.default_rng(2))[0]
    feeder = Feeder(session)
    feeder.pair(q)
    stamp, T = predictions[0]
    assert stamp == feeder.stamp                         # the pose's stamp
    np.testing.assert_allclose(T, reference.predict(q[None])[0], atol=1e-12)
    np.testing.assert_allclose(feeder.published[0], reference.predict(q[None]), atol=1e-12)
    OnlineLearner(reference).learn(q, ROBOT.fk(q[None])[0] @ TOOL, 'concurrent')
    np.testing.assert_allclose(session.fk(q[None]), reference.predict(q[None]), atol=1e-12)


def test_until_the_offset_is_estimated_moving_pairs_wait_and_are_counted(model_file):
    """Estimating the offset: a pair the lag could explain waits; at rest it is learned."""
    session = trained(model_file, estimate_time_offset=True)
    feeder = Feeder(session, np.eye(4))             # the intact robot
    rng = np.random.default_rng(4)
    for q in ROBOT.random_configurations(20, rng):  # a jump per sample: fast, model exact
        feeder.pair(q)
    assert session.learned == 0
    assert session.status(feeder.stamp).values[contract.KEY_HELD_FOR_TIME_OFFSET] == 20
    feeder.settle(ROBOT.random_configurations(1, rng)[0], count=10)
    # Every pair is learned or held; at rest all are learned but those still coming fast
    # from the last jump.
    held = session.timing_gate.held
    assert held <= 22 and session.learned == session.pairing.pairs - held
    assert session.learned >= 7
    learned = session.learned
    session.offset.confident = True                 # what a sure estimate sets
    for q in ROBOT.random_configurations(5, rng):
        feeder.pair(q)
    assert session.learned == learned + 5 and session.timing_gate.held == held


@pytest.mark.parametrize('mode', ['concurrent', 'n2_only'])
def test_a_lag_the_pairing_left_is_estimated_by_the_learner(model_file, mode):
    """A tracker stamping on arrival, 4 ms late, with the offset 0 and not estimated."""
    # Beside the deformation layer's numbers (core.deformation_layer), from the joints'
    # velocity the pairing gives, not from the residuals' level (core.residual_lag).
    session = trained(model_file, mode=mode)
    feeder = Feeder(session, np.eye(4))             # the intact robot
    _, q = motion_stream(Motion('trajectory', sample_hz=500.0), ROBOT, 3000,
                         np.random.default_rng(6))
    for k in range(len(q)):
        feeder.joint_state(q[k], stamp=2 * k * MS)
        if k >= 2 and (k - 2) % 5 == 0:             # a 100 Hz tracker, poses 4 ms late
            feeder.pose(q[k - 2], 2 * k * MS)
    session.tick(feeder.stamp)                      # the pairs still waiting
    values = session.status(feeder.stamp).values
    # The joint states paired are 4 ms later than the poses' capture: a lag of -4 ms.
    assert values[contract.KEY_RESIDUAL_LAG_MS] == pytest.approx(-4.0, abs=0.2)
    assert values[contract.KEY_HELD_FOR_LAG] == 0      # live, the timing gate's job
    online = session.online
    assert online.layer_lag != 0.0 and online.lag.lag == 0.0
    # Every pair learned, but the few the stale-tracker guard held (the arm at rest).
    assert session.learned == session.pairing.pairs - values[contract.KEY_STALE_POSES] > 550


def test_an_encoder_shift_on_real_robot_streams_is_refitted(model_file):
    """Concurrent, encoders +5 deg: a 500 Hz driver, a noisy 100 Hz tracker 4 ms late."""
    session = trained(model_file, mode='concurrent')
    shifted = ROBOT.with_encoder_offset(np.radians(5.0))
    rng = np.random.default_rng(9)
    _, q = motion_stream(Motion('trajectory', sample_hz=500.0), ROBOT, 12000, rng)
    q_test = ROBOT.random_configurations(300, np.random.default_rng(11))

    def error_mm():
        return pose_errors(session.decomp.predict(q_test), shifted.fk(q_test))[0].mean()

    before = error_mm()
    for k in range(len(q)):
        session.on_joint_state(2 * k * MS, q[k], 2 * k * MS, lambda pose: None)
        if k >= 2 and (k - 2) % 5 == 0:
            T = shifted.fk(q[k - 2][None])[0]
            T[:3, 3] += rng.normal(0.0, 2e-4, 3)
            session.on_pose(2 * k * MS, T, 2 * k * MS)
    session.tick(2 * len(q) * MS)
    values = session.status(2 * len(q) * MS).values
    assert values[contract.KEY_SHIFTS] == 1 and values[contract.KEY_UNEXPLAINED_SHIFTS] == 0
    assert values[contract.KEY_LAYER_REFITS] >= 1
    assert values[contract.KEY_RESIDUAL_LAG_MS] == pytest.approx(-4.0, abs=0.5)
    # The offline PSOM's own floor is 0.13 mm (measured: 0.17 after 2,400 pairs).
    assert before > 40.0 and error_mm() < 0.3


@pytest.mark.parametrize('learning', ['in_node', 'process'])
def test_the_tracker_orientation_noise_reaches_the_learner(model_file, learning):
    session = trained(model_file, tracker_orientation_noise=0.01, learning=learning)
    try:
        options = (session.online.options if learning == 'process'
                   else {'noise_orientation_std': session.online.noise_orientation_std})
        assert options['noise_orientation_std'] == 0.01
    finally:
        session.close()


@pytest.mark.parametrize('layer', [True, False])
def test_the_deformation_layer_parameter_reaches_the_learner(model_file, layer):
    """n2_only after a 1 cm tool: learned either way, by the layer or by the weights."""
    session = trained(model_file, mode='n2_only', deformation_layer=layer)
    assert (session.online.layer is not None) == layer
    feeder = Feeder(session, TOOL)
    q = ROBOT.random_configurations(60, np.random.default_rng(12))
    T = ROBOT.fk(q) @ TOOL

    def error_mm():
        return 1e3 * np.abs(session.decomp.predict(q)[:, :3, 3] - T[:, :3, 3]).max()

    before = error_mm()
    for qi in q:
        feeder.pair(qi)
    assert session.learned == len(q)
    assert error_mm() < 0.5 * before


def test_no_tracker_lag_holds_nothing_back(model_file):
    """max_tracker_lag 0: the user says the tracker's stamps are its capture times."""
    session = trained(model_file, estimate_time_offset=True, max_tracker_lag=0.0)
    feeder = Feeder(session, np.eye(4))
    for q in ROBOT.random_configurations(20, np.random.default_rng(4)):
        feeder.pair(q)
    assert session.timing_gate.held == 0 and session.learned == session.pairing.pairs > 0


def test_a_pose_is_learned_at_the_joints_interpolated_at_its_capture(model_file):
    """Pose stamped 8 ms after capture (pose_time_offset), between two joint states."""
    session = trained(model_file, pose_time_offset=0.008)
    reference = trained(model_file).decomp
    q1, q2 = np.zeros(5), np.full(5, 0.01)
    feeder = Feeder(session)
    feeder.joint_state(q1, stamp=100 * MS)
    feeder.pose((q1 + q2) / 2, 106 * MS + 8 * MS)        # captured at 106 ms: waits
    assert session.learned == 0 and session.pairing.pending == 1
    feeder.joint_state(q2, stamp=112 * MS)
    assert session.learned == 1
    q = q1 + (q2 - q1) * 0.5
    # With the joints' velocity the pairing interpolated with, as the session gives it.
    OnlineLearner(reference).learn(q, ROBOT.fk(q[None])[0] @ TOOL, 'concurrent',
                                   velocity=(q2 - q1) / 0.012)
    np.testing.assert_allclose(session.fk(q[None]), reference.predict(q[None]), atol=1e-12)


def test_other_devices_and_a_stray_publisher_are_not_learned(model_file):
    """A joint state far from the stream (another publisher) is refused; nothing around it."""
    session = trained(model_file, max_joint_speed=(10.0,))
    feeder = Feeder(session)
    feeder.pair(np.zeros(5))
    feeder.joint_state(np.full(5, 0.5))                  # 0.5 rad in 1 ms: refused
    feeder.pose(np.zeros(5), feeder.stamp)               # its stamp: no bracket by it
    feeder.pair(np.zeros(5))
    status = session.status(feeder.stamp)
    assert status.values[contract.rejected_key('joint_speed')] == 1
    # The pose at the stray's stamp is learned between the real states around it (q = 0).
    assert session.learned == 3
    # One stray state is a glitch; a run of them is a second publisher, named in the status.
    assert contract.CONDITION_SECOND_JOINT_SOURCE not in status.message
    for _ in range(5):
        feeder.joint_state(np.full(5, 0.5))
        feeder.pair(np.zeros(5))
    status = session.status(feeder.stamp)
    assert status.warning and contract.CONDITION_SECOND_JOINT_SOURCE in status.message
    assert session.learned == 8


def test_a_reverted_adaptation_is_named_while_the_mode_is_held(model_file):
    """The online learner's held state (test_online_motion.py makes one) reaches the status."""
    session = trained(model_file, mode='n1_only')
    status = session.status(0)
    assert contract.CONDITION_UNLEARNABLE_DEFORMATION not in status.message
    assert status.values[contract.KEY_ADAPTATIONS_REVERTED] == 0
    session.online.counters.update(adaptations_reverted=1, held_unlearnable=7,
                                   learning_held=1.0)
    status = session.status(0)
    assert status.warning and contract.CONDITION_UNLEARNABLE_DEFORMATION in status.message
    assert 'mode n1_only' in status.message
    assert status.values[contract.KEY_ADAPTATIONS_REVERTED] == 1
    assert status.values[contract.KEY_HELD_UNLEARNABLE] == 7


def test_stale_and_silent_tracker_and_clock_mismatch_are_named(model_file):
    session = trained(model_file)
    feeder = Feeder(session)
    q = np.zeros(5)
    feeder.pair(q)
    frozen = ROBOT.fk(q[None])[0] @ TOOL
    for k in range(1, 4):
        stamp = feeder.joint_state(np.full(5, 0.002 * k))     # the arm moves
        session.on_pose(stamp, frozen, stamp)                 # the tracker holds its frame
    status = session.status(feeder.stamp)
    assert status.warning and status.message.startswith(contract.CONDITION_TRACKER_FROZEN)
    assert status.values[contract.KEY_STALE_POSES] == 3 and session.learned == 1
    feeder.pair(np.full(5, 0.01))                             # a fresh frame ...
    later = feeder.joint_state(np.full(5, 0.01), stamp=feeder.stamp + 1500 * MS)
    assert contract.CONDITION_TRACKER_SILENT in session.status(later).message
    skewed = trained(model_file)
    feeder = Feeder(skewed)
    for _ in range(6):
        stamp = feeder.joint_state(q)
        feeder.pose(q, stamp - 5_000 * MS)                    # a tracker clock 5 s behind
    status = skewed.status(feeder.stamp)
    assert status.warning and contract.CONDITION_CLOCK_MISMATCH in status.message
    assert '-5.000 s' in status.message and skewed.learned == 0


def test_mode_rules():
    with pytest.raises(ConfigError, match='learns offline only'):
        CalibrationSession(make_config(learner_type='gmm'))
    session = CalibrationSession(make_config(learner_type='gmm', mode='frozen'))
    np.testing.assert_array_equal(session.fk(np.zeros((3, 5))), identity(3))   # untrained
    with pytest.raises(ConfigError, match='learns offline only'):
        session.set_learning('concurrent', ())
    assert session.config.mode == 'frozen'
    psom = CalibrationSession(make_config())
    with pytest.raises(ConfigError, match='needs 2 values'):
        psom.set_learning('n2_only', (0.5,))
    assert psom.config.mode == 'concurrent'
    psom.set_learning('n2_only', [0.0, 0.7])
    assert psom.config.mode == 'n2_only' and psom.config.rates() == [0.0, 0.7]


@pytest.mark.parametrize('changes, match', [
    ({'joint_lower': (0.0,) * 4}, 'joint_lower: needs 5 values'),
    ({'joint_upper': tuple(ROBOT.lower)}, 'every lower limit'),
    ({'reference': (9.0,) * 5}, 'reference: needs 5 values inside'),
    ({'chains': 9}, 'chains/grid')])
def test_clashing_config_is_refused(changes, match):
    with pytest.raises(ConfigError, match=match):
        CalibrationSession(make_config(**changes))


def test_config_from_node_parameters():
    params = {'joint_names': list(ROBOT.joint_names), 'joint_lower': list(ROBOT.lower),
              'joint_upper': list(ROBOT.upper), 'learning_rate': [], 'seed': 7,
              'diagnostics_period': 1.0}
    config = SessionConfig.from_params(params)
    assert config.seed == 7 and config.learning_rate == () and config.rates() is None


@pytest.mark.parametrize('changes, match', [
    ({'chains': 1}, '2 chains, not 1'), ({'learner_type': 'trig'}, 'learner type psom'),
    ({'joint_names': ('a', 'b', 'c', 'd', 'e')}, 'joints'),
    ({'joint_upper': (0.5,) * 5}, 'other joint ranges')])
def test_a_model_that_does_not_match_is_refused(model_file, changes, match):
    with pytest.raises(ModelFileError, match=match):
        trained(model_file, **changes)


def test_a_missing_model_file_starts_untrained(tmp_path):
    said = []
    session = CalibrationSession(make_config(model_path=str(tmp_path / 'none.npz')),
                                 info=said.append)
    assert not session.trained and 'starting untrained' in said[0]
    assert session.save_model()[0] and (tmp_path / 'none.npz').exists()
    assert CalibrationSession(make_config()).save_model() == (False, 'model_path is empty')


def test_rejections_and_status_counters(model_file):
    rejections = Rejections()
    session = CalibrationSession(make_config(model_path=str(model_file)), rejections)
    feeder = Feeder(session)
    feeder.pair(np.zeros(5))
    feeder.joint_state(np.zeros(5), stamp=feeder.stamp)  # the stamp of the last one again
    feeder.joint_state(np.full(5, 2.0))                  # out of range: neither predicted
    feeder.joint_state(np.zeros(5))                      # without a pose: normal traffic
    feeder.pair(np.zeros(5))
    feeder.pose(np.zeros(5), feeder.stamp + MS)          # never bracketed ...
    session.tick(feeder.stamp + 600 * MS)                # ... dropped after pair_timeout
    status = session.status(feeder.stamp)
    assert status.trained and status.message == 'online, mode concurrent'
    values = status.values
    assert values[contract.KEY_SAMPLES_LEARNED] == 2
    assert values[contract.KEY_PREDICTIONS] == 3
    assert values[contract.KEY_SAMPLES_REJECTED] == 2
    assert values[contract.rejected_key('out_of_range')] == 1
    assert values[contract.rejected_key('duplicate_stamp')] == 1
    assert values[contract.KEY_POSES_DROPPED] == 1
    assert values[contract.dropped_key('pair_timeout')] == 1
    assert values[contract.KEY_PAIRS] == 2 and values[contract.KEY_TIME_OFFSET_MS] == 0
    assert values[contract.KEY_PHASE] == contract.PHASE_ONLINE
    assert values[contract.KEY_CLOCK_JUMPS] == 0
    summary = rejections.summary()               # what the node logs once per period
    assert summary.startswith('ignored 2 messages: ') and 'duplicate_stamp 1 (1 so far' in summary
    assert 'out_of_range 1 (1 so far; latest joint_states (joint positions' in summary
    assert rejections.summary() is None          # nothing new since
    feeder.joint_state(np.full(5, 2.0))
    assert rejections.summary().startswith('ignored 1 messages: out_of_range 1 (2 so far')


@pytest.mark.parametrize('mode', ['n2_only', 'concurrent'])
def test_a_refused_outlier_is_counted_in_the_status(model_file, mode):
    session = trained(model_file, mode=mode)
    feeder = Feeder(session, np.eye(4))
    q = ROBOT.random_configurations(40, np.random.default_rng(7))
    for qi in q[:-1]:
        feeder.pair(qi)
    glitch = np.eye(4)
    glitch[:3, 3] = [0.3, 0.0, 0.0]         # one tracker glitch, 0.3 m off
    before = session.fk(q[-1:])
    feeder.tool = glitch
    feeder.pair(q[-1])
    np.testing.assert_array_equal(session.fk(q[-1:]), before)
    values = session.status(feeder.stamp).values
    assert values[contract.KEY_UPDATES_REFUSED] == 1
    assert values[contract.KEY_SAMPLES_LEARNED] == len(q) - 1
    assert values[contract.KEY_SHIFTS] == values[contract.KEY_SHIFTS_REVERTED] == 0
    for q_i in ROBOT.random_configurations(10, np.random.default_rng(8)):
        feeder.pair(q_i)                    # still 0.3 m off: a persistent shift
    assert session.status(feeder.stamp).values[contract.KEY_SHIFTS] == 1


def test_an_offline_phase_restarts_the_online_guards(model_file):
    session = trained(model_file, mode='n2_only')
    feeder = Feeder(session, np.eye(4))
    for qi in ROBOT.random_configurations(20, np.random.default_rng(8)):
        feeder.pair(qi)
    assert session.online.counters['updates'] == 20
    train(session, feeder.stamp)
    assert session.online.decomp is session.decomp
    assert session.online.counters['updates'] == 0


def test_a_clock_jump_is_counted_and_no_pair_straddles_it(model_file):
    warned = []
    session = CalibrationSession(make_config(model_path=str(model_file)), warn=warned.append)
    feeder = Feeder(session)
    feeder.stamp = 10_000 * MS
    q = np.zeros(5)
    feeder.pair(q)
    feeder.joint_state(q, stamp=feeder.stamp - 5_000 * MS)     # the clock restarted
    assert session.status(feeder.stamp).values[contract.KEY_CLOCK_JUMPS] == 1
    assert 'clock jumped back on joint_states' in warned[0]
    feeder.pose(q, 10_000 * MS + MS)                           # a pose of the old epoch
    assert session.learned == 1


def test_ik_on_the_model(model_file):
    session = trained(model_file)
    q = ROBOT.random_configurations(1, np.random.default_rng(4))[0]
    result, unreachable = session.solve_ik(session.fk(q[None])[0])
    assert unreachable is None and result.position_residual_m <= 1e-4
    far = np.eye(4)
    far[:3, 3] = [10.0, 0.0, 0.0]
    assert 'mm' in session.solve_ik(far)[1]


@pytest.mark.parametrize('window, first', [(0.0, 9), (0.0035, 6), (0.005, 4)])
def test_a_drained_batch_is_paired_whole_and_only_its_newest_answered(
        model_file, window, first):
    session = CalibrationSession(make_config(model_path=str(model_file),
                                             answer_window=window))
    rng = np.random.default_rng(3)
    q = rng.uniform(ROBOT.lower, ROBOT.upper, size=(2, 5))
    # A backlog: 10 joint states 1 ms apart moving from q[0] to q[1], then poses between them.
    path = q[0] + np.linspace(0, 1, 10)[:, None] * (q[1] - q[0])
    batch = [(k * MS, path[k]) for k in range(10)]
    answered = []
    session.on_joint_states(batch, 10 * MS, lambda stamp, T: answered.append((stamp, T)))
    # Those stamped within answer_window of the newest, oldest first, each its own pose.
    assert [stamp for stamp, _ in answered] == [k * MS for k in range(first, 10)]
    for (stamp, T), k in zip(answered, range(first, 10)):
        np.testing.assert_allclose(T, session.fk(path[k][None]))
    values = session.status(10 * MS).values
    assert values[contract.KEY_PREDICTIONS] == 10 - first
    assert values[contract.KEY_PREDICTIONS_SKIPPED] == first
    # Every joint state of the batch is in the pairing: a pose at 2.5 ms is bracketed.
    session.on_poses([(int(2.5 * MS), ROBOT.fk(path[2:3])[0])], 10 * MS)
    values = session.status(10 * MS).values
    assert values[contract.KEY_PAIRS] == 1
    # ... and reaches the online learner (whose guards may refuse it: a pose 0.5 ms off).
    assert values[contract.KEY_SAMPLES_LEARNED] + values[contract.KEY_UPDATES_REFUSED] == 1


@pytest.mark.parametrize('sent, answered_from', [
    # A driver that fell 9 ms behind sends its states in one burst: none was delayed here.
    ([None] + [20 * MS + k * 10_000 for k in range(1, 10)], 0),
    # The learner was busy: they were published 1 ms apart, as stamped, 3 ms after it.
    ([None] + [(3 + k) * MS for k in range(1, 10)], 8),
    # No message info at all (one executor-handed message each): the stamps decide.
    ([None] * 10, 8)])
def test_the_answer_window_is_measured_between_publication_times(
        model_file, sent, answered_from):
    session = CalibrationSession(make_config(model_path=str(model_file), answer_window=0.0015))
    q = np.random.default_rng(4).uniform(ROBOT.lower, ROBOT.upper, size=(10, 5)) * 0.01
    answered = []
    session.on_joint_states([(k * MS, q[k]) for k in range(10)], 30 * MS,
                            lambda stamp, T: answered.append(stamp), sent)
    assert answered == [k * MS for k in range(answered_from, 10)]
    values = session.status(30 * MS).values
    assert values[contract.KEY_PREDICTIONS_SKIPPED] == answered_from


def test_publication_times_fill_the_unknown_from_the_next_delay():
    # The first (handed over by the executor) takes the second's delay after its stamp.
    assert publication_times([10, 20, 30], [None, 25, 36]) == [15, 25, 36]
    assert publication_times([10, 20, 30], [None, None, 31]) == [11, 21, 31]
    assert publication_times([10, 20, 30], [12, 25, None]) == [10, 20, 30]   # none after
    assert publication_times([], []) == []


def test_pairs_beyond_the_learn_buffer_are_skipped_and_counted(model_file):
    session = CalibrationSession(make_config(model_path=str(model_file), learn_buffer=3))
    q = np.zeros(5)
    poses = [(k * MS + MS // 2, ROBOT.fk(q[None])[0]) for k in range(8)]
    session.on_joint_state(0, q, 0, lambda T: None)
    session.on_poses(poses, 0)                   # nothing brackets them yet
    session.on_joint_state(9 * MS, q, 9 * MS, lambda T: None)   # completes 8 pairs at once
    session.tick(9 * MS)                                         # after a batch: one
    session.tick(9 * MS)                                         # quiet: those still waiting
    values = session.status(9 * MS).values
    assert values[contract.KEY_PAIRS] == 8
    assert values[contract.KEY_SAMPLES_LEARNED] == 3             # the newest 3
    assert values[contract.KEY_POSES_SKIPPED] == 5


def test_a_batch_learns_a_few_pairs_and_the_rest_follow(model_file):
    # Each batch of messages learns LEARN_PER_BATCH pairs, and so does a tick while the
    # streams flow; a tick after none (the streams stopped) learns every one waiting.
    session = CalibrationSession(make_config(model_path=str(model_file)))
    q = np.zeros(5)
    count = 6 * LEARN_PER_BATCH
    session.on_joint_state(0, q, 0, lambda T: None)
    session.on_poses([(k * MS + MS // 2, ROBOT.fk(q[None])[0]) for k in range(count)], 0)
    session.on_joint_state(count * MS, q, count * MS, lambda T: None)
    learned = [session.status(0).values[contract.KEY_SAMPLES_LEARNED]]
    session.on_joint_state((count + 1) * MS, q, (count + 1) * MS, lambda T: None)
    learned.append(session.status(0).values[contract.KEY_SAMPLES_LEARNED])
    for _ in range(2):
        session.tick((count + 1) * MS)
        learned.append(session.status(0).values[contract.KEY_SAMPLES_LEARNED])
    assert learned == [LEARN_PER_BATCH, 2 * LEARN_PER_BATCH, 3 * LEARN_PER_BATCH, count]
    assert session.status(0).values[contract.KEY_POSES_SKIPPED] == 0


def test_a_learning_process_learns_the_pairs_the_session_would_learn(model_file):
    in_node, in_process = trained(model_file), trained(model_file, learning='process')
    try:
        qs = ROBOT.random_configurations(20, np.random.default_rng(4))
        for session in (in_node, in_process):
            feeder = Feeder(session)
            for k, q in enumerate(qs):
                feeder.pair(q)
                if session is in_process and k % 5 == 4:
                    # Reports arrive while later pairs are sent, as on a live stream.
                    in_process.online.wait()
        in_process.online.wait()
        values = in_process.status(0).values
        assert values[contract.KEY_SAMPLES_LEARNED] == in_node.learned == 20
        assert values[contract.KEY_POSES_SKIPPED] == 0
        np.testing.assert_allclose(in_process.fk(qs), in_node.fk(qs), rtol=0, atol=1e-12)
        assert np.abs(in_node.fk(qs) - trained(model_file).fk(qs)).max() > 1e-4
    finally:
        in_process.close()


def test_pairs_beyond_the_learn_rate_are_thinned_evenly_and_counted(model_file):
    session = trained(model_file, max_learn_rate_hz=100.0)
    feeder = Feeder(session)
    qs = ROBOT.random_configurations(250, np.random.default_rng(5))
    for q in qs:                                # 1 kHz for 250 ms
        feeder.pair(q)
    values = session.status(0).values
    learned = values[contract.KEY_SAMPLES_LEARNED]
    # One every 10 ms of stamps (and one on the bucket's spare token).
    assert 25 <= learned <= 27
    assert values[contract.KEY_PAIRS_THINNED] == values[contract.KEY_PAIRS] - learned > 200
    assert values[contract.KEY_POSES_SKIPPED] == 0


def test_a_tracker_at_the_learn_rate_with_jitter_loses_no_pair():
    rate = LearnRate(100.0)
    # A tracker's frames on its own 10 ms clock, each stamped up to 2 ms early or late.
    stamps = (np.arange(1, 1001) * 10e6
              + np.random.default_rng(6).uniform(-2e6, 2e6, 1000)).astype(int)
    assert all(rate.admits(int(stamp)) for stamp in stamps)
    assert rate.thinned == 0
    assert LearnRate(0.0).admits(0) and LearnRate(0.0).admits(0)      # 0: every pair


def test_predicted_pose_rate_caps_the_answers(model_file):
    session = CalibrationSession(make_config(model_path=str(model_file),
                                             predicted_pose_rate_hz=100.0))
    answered = []
    for k in range(50):                          # 1 kHz for 50 ms: 5 answers at 100 Hz
        session.on_joint_state(k * MS, np.zeros(5), k * MS, answered.append)
    values = session.status(50 * MS).values
    assert len(answered) == values[contract.KEY_PREDICTIONS] == 5
    assert values[contract.KEY_PREDICTIONS_SKIPPED] == 45


@pytest.mark.parametrize('change, match', [
    ({'predicted_pose_rate_hz': -1.0}, 'predicted_pose_rate_hz'),
    ({'answer_window': -0.001}, 'answer_window'), ({'answer_window': np.nan}, 'answer_window'),
    ({'learn_buffer': 0}, 'learn_buffer'), ({'max_tracker_lag': -0.01}, 'max_tracker_lag'),
    ({'learning': 'thread'}, 'learning'), ({'max_learn_rate_hz': -1.0}, 'max_learn_rate_hz'),
    ({'max_learn_rate_hz': np.nan}, 'max_learn_rate_hz'),
    ({'max_tracker_lag': np.inf}, 'max_tracker_lag')])
def test_bad_shedding_and_gate_settings_are_config_errors(change, match):
    with pytest.raises(ConfigError, match=match):
        CalibrationSession(make_config(**change))


def test_the_time_offset_is_estimated_from_the_pairs(model_file):
    """Tracker stamps 10 ms after capture, unknown to the session: found from pairs alone."""
    session = trained(model_file, mode='frozen', estimate_time_offset=True,
                      max_joint_speed=(10.0,))
    lag = 10 * MS
    joint_t = np.arange(0, 30_000, 4) * MS                     # 250 Hz
    pose_t = np.arange(3, 30_000, 10) * MS                     # 100 Hz, off the joint ticks
    q_joint = smooth_configuration(ROBOT.lower, ROBOT.upper, joint_t / 1e9)
    T_pose = ROBOT.fk(smooth_configuration(ROBOT.lower, ROBOT.upper, pose_t / 1e9))
    events = sorted([(int(t), 0, i) for i, t in enumerate(joint_t)]
                    + [(int(t) + lag, 1, i) for i, t in enumerate(pose_t)])
    next_tick = 0
    for now, stream, i in events:
        if stream == 0:
            session.on_joint_state(now, q_joint[i], now, None)
        else:
            session.on_pose(now, T_pose[i], now)
        if now >= next_tick:
            session.tick(now)
            next_tick += 500 * MS
    values = session.status(events[-1][0]).values
    assert values[contract.KEY_TIME_OFFSET_ESTIMATED]
    assert abs(values[contract.KEY_TIME_OFFSET_MS] - 10.0) < 1.0
    assert session.pairing.pairs > 0.99 * len(pose_t)
