"""The residual lag of the joint states behind the poses: estimated and undone (issue 11)."""

from kdecomp_ros.core.residual_lag import ResidualLag, SETTLE_PAIRS, Stamped
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.experiments.motion import Motion, motion_stream
import numpy as np
import pytest

# A linear stand-in for the model: its pose velocity is exactly A q'.
A = np.random.default_rng(7).normal(size=(12, 5)) * 0.3


def _stream(stamp_ms, count=3000):
    motion = Motion('trajectory', stamp_error_ms=stamp_ms)
    paired, observed = motion_stream(motion, load_robot('paper5'), count,
                                     np.random.default_rng(3))
    return paired, observed, motion.stamps(count)


def _run(lag, paired, observed, stamps):
    """Feed the stream; return the corrected q of every released sample and its index."""
    corrected, index = [], []
    for k, (q, stamp) in enumerate(zip(paired, stamps)):
        held = lag.push(Stamped(q, A @ observed[k], stamp, A @ q))
        if held is None:
            continue
        if held.pose_velocity is not None:
            lag.update(held.sample.T - A @ held.q, held.pose_velocity)
        corrected.append(held.q)
        index.append(k - 1)
    return np.array(corrected), np.array(index)


@pytest.mark.parametrize('stamp_ms', [4.0, -4.0, 12.0])
def test_the_lag_is_estimated_and_the_joint_state_at_the_pose_recovered(stamp_ms):
    paired, observed, stamps = _stream(stamp_ms)
    lag = ResidualLag()
    corrected, index = _run(lag, paired, observed, stamps)
    assert lag.lag * 1e3 == pytest.approx(stamp_ms, abs=0.05)
    late = slice(len(index) // 2, None)
    error = np.abs(corrected[late] - observed[index[late]]).max(axis=1)
    given = np.abs(paired[index[late]] - observed[index[late]]).max(axis=1)
    # Interpolated between the sample and its neighbour on the lag's side: exact but where
    # a joint reaches its target within the interval.
    assert np.median(error) < 0.01 * np.median(given)
    assert error.mean() < 0.05 * given.mean()


def test_no_lag_is_estimated_when_there_is_none():
    paired, observed, stamps = _stream(0.0)
    lag = ResidualLag()
    _run(lag, paired, observed, stamps)
    assert abs(lag.lag) < 1e-6


def test_samples_without_a_neighbour_in_time_are_released_as_given():
    lag = ResidualLag()
    rng = np.random.default_rng(0)
    q = rng.uniform(-2, 2, size=(4, 5))
    assert lag.push(Stamped(q[0], None, 0.0, A @ q[0])) is None
    # i.i.d. configurations 10 ms apart: no neighbour (steps above max_step).
    held = lag.push(Stamped(q[1], None, 0.01, A @ q[1]))
    assert np.array_equal(held.sample.q, q[0]) and np.array_equal(held.q, q[0])
    assert held.pose_velocity is None and held.step is None
    # A gap of 1 s (an occlusion): none either.
    near = q[1] + 0.01
    held = lag.push(Stamped(near, None, 1.01, A @ near))
    assert np.array_equal(held.q, q[1]) and held.pose_velocity is None
    # Stamps going back: none.
    assert lag.push(Stamped(near + 0.01, None, 1.0, A @ near)).pose_velocity is None


@pytest.mark.parametrize('side', [0.004, -0.004])
def test_the_step_a_sample_is_weighed_by_is_on_the_lag_s_side(side):
    # A joint starting to move at the sample: at rest before it, moving after it.
    lag = ResidualLag()
    q = [np.zeros(5), np.zeros(5), np.full(5, 0.01)]
    for k in range(2):
        lag.push(Stamped(q[k], None, 0.01 * k, A @ q[k]), side)
    held = lag.push(Stamped(q[2], None, 0.02, A @ q[2]), side)
    later, earlier = (q[2], q[1]) if side > 0 else (q[1], q[0])
    np.testing.assert_allclose(held.pose_velocity, A @ (later - earlier) / 0.01)
    assert held.step == pytest.approx(float(np.sum((A @ (later - earlier)) ** 2)))
    assert (held.step > 0.0) == (side > 0)


def test_the_lag_waits_for_enough_pairs_and_is_clipped():
    lag = ResidualLag(max_lag=0.01)
    v = np.ones(12)
    for _ in range(SETTLE_PAIRS - 1):
        lag.update(0.0102 * v, v)        # residuals of a 10.2 ms lag
    assert not lag.settled and lag.lag == 0.0
    lag.update(0.0102 * v, v)
    assert lag.settled and lag.lag == 0.01


def test_residuals_no_lag_up_to_max_lag_can_make_are_not_used():
    lag = ResidualLag(max_lag=0.01)
    v = np.ones(12)
    for _ in range(2 * SETTLE_PAIRS):
        lag.update(0.03 * v, v)          # 30 ms: the model's error, not a lag
    # Settled all the same (the learner waits no longer), with no lag to use.
    assert lag.settled and lag.lag == 0.0


def test_a_lag_that_does_not_explain_the_residuals_is_not_used():
    # After a deformation the residuals are the model's error, barely related to v.
    lag = ResidualLag()
    rng = np.random.default_rng(5)
    for _ in range(2 * SETTLE_PAIRS):
        v = rng.normal(size=12)
        lag.update(rng.normal(size=12) * 0.05 + 0.004 * v, v)
    assert lag.settled and lag.lag == 0.0


def test_moving_the_pairing_moves_the_lag_left():
    lag = ResidualLag()
    v = np.ones(12)
    for _ in range(SETTLE_PAIRS):
        lag.update(0.004 * v, v)
    lag.move(-0.004)                     # the pairing now takes the offset into account
    assert lag.lag == pytest.approx(0.0, abs=1e-12)
    lag.update(0.0 * v, v)               # and the residuals agree
    assert lag.lag == pytest.approx(0.0, abs=1e-12)


def test_moving_the_pairing_makes_up_no_lag_where_none_was_estimated():
    # A live session's first offset estimate moves the pairing by 8 ms while the learner
    # has seen only pairs at rest: nothing is known of the lag left.
    lag = ResidualLag()
    for _ in range(10):
        lag.update(np.full(12, 1e-5), np.zeros(12))
    lag.move(0.008)
    assert not lag.settled and lag.lag == 0.0


def test_bad_settings_are_refused():
    for name in ('window', 'max_lag', 'max_gap', 'max_step'):
        with pytest.raises(ValueError, match=name):
            ResidualLag(**{name: 0.0})
