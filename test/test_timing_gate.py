"""TimingGate: moving pairs wait for a sure time offset unless the model is far off."""

from kdecomp_ros.calibration.timing_gate import TimingGate
from kdecomp_ros.core.se3 import identity
import numpy as np

PERIOD_NS = 8_333_333           # a 120 Hz tracker


def pose_at(x: float) -> np.ndarray:
    T = identity()
    T[0, 3] = x
    return T


def feed(gate, speed, residual, sure=False, count=20):
    """Pairs moving at `speed` m/s with the model `residual` m off; return the admitted."""
    admitted = []
    for k in range(count):
        predicted = pose_at(speed * k * PERIOD_NS / 1e9)
        observed = pose_at(predicted[0, 3] + residual)
        admitted.append(gate.admits(k * PERIOD_NS, predicted, observed, sure))
    return admitted[1:]         # the first pair has no speed yet


def test_a_moving_pair_the_lag_explains_waits_and_is_counted():
    gate = TimingGate()
    # 0.5 m/s with a tracker 8 ms late: 4 mm residual, 12.5 mm possible timing error.
    assert not any(feed(gate, 0.5, 0.004))
    assert gate.held == 20


def test_at_rest_or_far_off_or_once_sure_pairs_are_learned():
    assert all(feed(TimingGate(), 0.0, 0.0002))         # at rest: noise only
    assert all(feed(TimingGate(), 0.5, 0.1))            # a 0.1 m tool not learned yet
    gate = TimingGate()
    assert all(feed(gate, 0.5, 0.004, sure=True))
    assert gate.held == 0


def test_after_a_gap_the_speed_is_unknown_and_the_pair_waits():
    gate = TimingGate()
    assert gate.admits(0, pose_at(0.0), pose_at(0.0), False) is False
    assert gate.admits(PERIOD_NS, pose_at(0.0), pose_at(0.0), False) is True
    assert gate.admits(PERIOD_NS + 10 ** 9, pose_at(0.0), pose_at(0.0), False) is False


def test_the_model_learning_at_rest_is_no_motion():
    # At rest the model moves towards the pose by half the residual per pair: judged by
    # its own change that is motion; with its pose at the previous joints, by the
    # current model, the gate sees the arm at rest.
    told, untold = TimingGate(), TimingGate()
    T = pose_at(0.01)
    for k in range(8):
        x = 0.01 * (1.0 - 0.5 ** k)
        told.admits(k * PERIOD_NS, pose_at(x), T, False, pose_at(x))
        untold.admits(k * PERIOD_NS, pose_at(x), T, False)
    assert told.held == 1                      # the first pair: no speed yet
    assert untold.held == 8
