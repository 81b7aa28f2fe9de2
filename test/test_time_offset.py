"""The tracker-vs-joints time offset, estimated from trajectory motion with a noisy tracker."""

from kdecomp_ros.calibration.pairing import TimePairing
from kdecomp_ros.calibration.time_offset import fit_offset, TimeOffsetEstimator
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.se3 import translation
import numpy as np
import pytest

ROBOT = load_robot('ur5')
JOINT_HZ, TRACKER_HZ = 500.0, 120.0
NOISE_M = 0.0002
S = 1_000_000_000


def trajectory(seconds: float, rng: np.random.Generator):
    """
    Return q(t) of a smooth multi-joint trajectory: a new random target every 1-2 s.

    Each move is a quintic (zero speed and acceleration at both ends) lasting until the next
    target, with a step small enough that no joint exceeds 1 rad/s.
    """
    starts, q0s, steps = [0.0], [(ROBOT.lower + ROBOT.upper) / 2], []
    while starts[-1] < seconds:
        duration = rng.uniform(1.0, 2.0)
        reach = duration * 8 / 15                   # quintic peak speed = 15/8 step/duration
        target = np.clip(q0s[-1] + rng.uniform(-reach, reach, ROBOT.n),
                         ROBOT.lower, ROBOT.upper)
        steps.append(target - q0s[-1])
        q0s.append(target)
        starts.append(starts[-1] + duration)
    starts = np.array(starts)

    def q_at(t: np.ndarray) -> np.ndarray:
        k = np.clip(np.searchsorted(starts, t, side='right') - 1, 0, len(steps) - 1)
        s = np.clip((t - starts[k]) / (starts[k + 1] - starts[k]), 0.0, 1.0)
        blend = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
        return np.stack(q0s[:-1])[k] + blend[:, None] * np.stack(steps)[k]
    return q_at


def recording(offset: float, seconds: float, seed: int, dropout: float = 0.03):
    """Return joint stamps/q at 500 Hz and tracker stamps/positions at 120 Hz, lagging offset."""
    rng = np.random.default_rng(seed)
    q_at = trajectory(seconds, rng)
    joint_t = np.arange(0.0, seconds, 1 / JOINT_HZ)
    capture = np.arange(0.0, seconds, 1 / TRACKER_HZ) + rng.uniform(0, 1 / JOINT_HZ)
    capture = capture[rng.random(len(capture)) >= dropout]          # occlusions
    positions = ROBOT.fk(q_at(capture))[:, :3, 3]
    positions += rng.normal(0.0, NOISE_M, positions.shape)
    return joint_t, q_at(joint_t), capture + offset, positions


def positions_of(robot):
    """Return the position model of a robot: q (m, n) -> (m, 3)."""
    return lambda q: robot.fk(q)[:, :3, 3]


def feed(estimator, model, joint_t, joint_q, pose_t, positions, every=2.0):
    """
    Stream both recordings in stamp order as the learner's session does, updating every 2 s.

    The streams go through a TimePairing that uses the offset in use; the estimator is fed
    the pairs it completes (each message arrives at its stamp).
    """
    events = sorted([(t, 0, i) for i, t in enumerate(joint_t)]
                    + [(t, 1, i) for i, t in enumerate(pose_t)])
    pairing = TimePairing()
    next_update = every
    for t, stream, i in events:
        stamp = round(t * S)
        if stream == 0:
            pairs = pairing.add_joint_state(stamp, joint_q[i], stamp)
        else:
            pairs = pairing.add_pose(stamp, translation(positions[i]), stamp)
        for pair in pairs:
            estimator.add_pair(pair.stamp, pair.joint_stamp, pair.q, pair.T[:3, 3])
        if t >= next_update:
            if estimator.update(model):
                pairing.time_offset_ns = round(estimator.offset * S)
            next_update += every
    estimator.update(model)
    return pairing


# The learned model is never exact: one a few mm off (an unlearned tool and encoder offset)
# must give the offset as well as the exact kinematics.
MODELS = {'exact': ROBOT,
          'mm_off': ROBOT.with_tool([0.002, 0.001, -0.002]).with_encoder_offset(
              np.full(ROBOT.n, 0.002))}


@pytest.mark.parametrize('model', sorted(MODELS))
@pytest.mark.parametrize('offset', [0.0, 0.008, 0.025])
def test_offset_within_1ms_after_30s_of_trajectory_motion(offset, model):
    joint_t, joint_q, pose_t, positions = recording(offset, 30.0, seed=round(offset * 1e3))
    estimator = TimeOffsetEstimator(initial=0.0)
    feed(estimator, positions_of(MODELS[model]), joint_t, joint_q, pose_t, positions)
    assert estimator.confident
    assert abs(estimator.offset_ms - offset * 1e3) < 1.0


def test_no_motion_gives_no_estimate_and_keeps_the_initial_value():
    rng = np.random.default_rng(3)
    joint_t = np.arange(0.0, 10.0, 1 / JOINT_HZ)
    joint_q = np.tile(ROBOT.lower / 2, (len(joint_t), 1))
    pose_t = np.arange(0.0, 10.0, 1 / TRACKER_HZ)
    positions = ROBOT.fk(joint_q[:1])[0, :3, 3] + rng.normal(0, NOISE_M, (len(pose_t), 3))
    estimator = TimeOffsetEstimator(initial=0.004)
    feed(estimator, positions_of(ROBOT), joint_t, joint_q, pose_t, positions)
    assert estimator.offset_ms == pytest.approx(4.0) and not estimator.confident


def test_a_model_that_does_not_describe_the_arm_is_not_trusted():
    joint_t, joint_q, pose_t, positions = recording(0.008, 30.0, seed=5)
    deformed = ROBOT.with_tool([0.0, 0.0, 0.1])         # a new tool, not learned yet
    estimator = TimeOffsetEstimator(initial=0.0)
    feed(estimator, positions_of(deformed), joint_t, joint_q, pose_t, positions)
    assert estimator.last is not None and estimator.last.residual_rms > 0.001
    assert not estimator.confident and estimator.offset == 0.0


def test_the_estimate_is_an_honest_least_squares_fit():
    joint_t, joint_q, pose_t, positions = recording(0.012, 20.0, seed=9, dropout=0.0)
    estimate = fit_offset(pose_t, positions, joint_t, joint_q, positions_of(ROBOT), 0.0, 0.25)
    assert abs(estimate.offset - 0.012) < 3 * estimate.std_error + 1e-4
    assert estimate.residual_rms == pytest.approx(NOISE_M, rel=0.2)
    # Starting beyond the search range: no estimate rather than a wrong one.
    assert fit_offset(pose_t, positions, joint_t, joint_q, positions_of(ROBOT), 0.0,
                      0.005) is None


def test_bad_settings_are_refused():
    with pytest.raises(ValueError):
        TimeOffsetEstimator(window=0.0)
    with pytest.raises(ValueError):
        TimeOffsetEstimator(agreeing=0)


def test_a_new_offset_in_use_keeps_the_joint_samples_increasing():
    # Joint stamps are the pose stamps minus the offset in use: when it grows by 10 ms,
    # the next pairs' joint samples lie before the newest ones, which give way.
    estimator = TimeOffsetEstimator()
    q = np.zeros(ROBOT.n)
    for k in range(10):
        estimator.add_pair(k * 4_000_000, k * 4_000_000, q, np.zeros(3))
    for k in range(10, 20):
        estimator.add_pair(k * 4_000_000, k * 4_000_000 - 10_000_000, q, np.zeros(3))
    joint_stamps = [stamp for stamp, _ in estimator._joints]
    assert np.all(np.diff(joint_stamps) > 0)
    assert joint_stamps[-1] == 19 * 4_000_000 - 10_000_000
    assert len(estimator._poses) == 20           # every pose stays
