"""A lag estimated beside one chain's Kalman filter (core.lag_bias; issue 11)."""

from kdecomp_ros.core.lag_bias import LagBias
from kdecomp_ros.core.online import OnlineLearner
from kdecomp_ros.core.residual_lag import MIN_EXPLAINED
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.experiments.fit_adapt import adapt_experiment, online_setting
from kdecomp_ros.experiments.motion import Motion
import numpy as np
import pytest

NOISE = {'noise_position_mm': 0.2, 'noise_orientation_deg': 0.05}


def _segments(count, rng, p=6, length=10):
    """Yield a linear stand-in for a trajectory: h drifts, c is constant per segment."""
    h = np.ones(p)
    c = rng.normal(size=12)
    for k in range(count):
        if k % length == 0:
            c = rng.normal(size=12)
        h = h + 0.02 * rng.normal(size=p)
        yield h.copy(), c


def _filter(lag, steps, measured, noise=1e-4, seed=0):
    """
    Run a Kalman filter of (p, 12) weights with `lag` beside it (None: none); return them.

    `measured(k, h, c)` is the k-th sample's target without its noise.
    """
    rng = np.random.default_rng(seed)
    p = len(steps[0][0])
    P = np.eye(p)
    W = np.zeros((p, 12))
    for k, (h, c) in enumerate(steps):
        y = measured(k, h, c) + noise * rng.normal(size=12)
        Ph = P @ h
        variance = h @ Ph + noise ** 2
        gain = Ph / variance
        if lag is None:
            W = W + np.outer(gain, y - h @ W)
        else:
            base = lag.weights(W)
            W = lag.step(h, gain, y - h @ base, c, variance)
        P = P - np.outer(gain, Ph) + 1e-6 * np.eye(p)
    return W


def test_the_lag_is_told_from_the_map_where_the_velocity_changes():
    # Along a segment the lag's error tau c is a constant the weights can absorb; a plain
    # filter does, and its map is off.  Beside it the lag is found and the map is right.
    rng = np.random.default_rng(1)
    W_true = rng.normal(size=(6, 12))
    steps = list(_segments(3000, np.random.default_rng(2)))
    lag = LagBias(prior_std=0.05, window=500, max_lag=0.05)

    def lagged(k, h, c):
        return h @ W_true + 0.004 * c

    W = _filter(lag, steps, lagged)
    plain = _filter(None, steps, lagged)
    assert lag.lag == pytest.approx(0.004, abs=2e-4)
    error = np.abs(W - W_true).max()
    assert error < 0.2 * np.abs(plain - W_true).max()
    # No lag: none is made up.
    none = LagBias(prior_std=0.05, window=500, max_lag=0.05)
    _filter(none, steps, lambda k, h, c: h @ W_true)
    assert abs(none.lag) < 2e-4


def test_a_misfit_the_chain_cannot_express_is_not_taken_for_a_lag():
    # The stream depends on a variable the chain does not see (as n2_only after an encoder
    # shift in N1), and that variable moves with the velocity: its estimate is not used.
    rng = np.random.default_rng(5)
    W_true = rng.normal(size=(6, 12))
    hidden = rng.normal(size=12)
    lag = LagBias(prior_std=0.05, window=500, max_lag=0.05)
    _filter(lag, list(_segments(3000, np.random.default_rng(6))),
            lambda k, h, c: h @ W_true + np.sin(0.05 * k) * hidden + 0.004 * c * (k % 7 == 0))
    assert abs(lag.estimate) > 1e-4               # its misfit read as a lag...
    assert lag.explained < MIN_EXPLAINED and lag.lag == 0.0    # ...explains nothing: unused


def test_a_move_keeps_the_weights_and_a_restore_undoes_a_step():
    lag = LagBias(prior_std=0.05, window=500, max_lag=0.05)
    rng = np.random.default_rng(3)
    W = lag.weights(rng.normal(size=(4, 12)))
    h, c = rng.normal(size=4), rng.normal(size=12)
    state = lag.snapshot()
    stepped = lag.step(h, 0.1 * h, rng.normal(size=12), c, 1.0)
    assert lag.estimate != 0.0 and not np.array_equal(stepped, W)
    assert lag.explained >= MIN_EXPLAINED             # one step: all of it
    before = lag.base + lag.sensitivity * lag.lag
    lag.move(0.002)
    assert np.allclose(lag.base + lag.sensitivity * lag.lag, before)
    lag.restore(state)
    assert lag.estimate == 0.0 and np.array_equal(lag.base, W)
    lag.move(0.002)                                   # nothing estimated: none made up
    assert lag.estimate == 0.0


def test_weights_moved_by_anything_else_start_the_filter_afresh():
    lag = LagBias(prior_std=0.05, window=500, max_lag=0.05)
    rng = np.random.default_rng(4)
    W = lag.weights(rng.normal(size=(4, 12)))
    W = lag.step(rng.normal(size=4), rng.normal(size=4), rng.normal(size=12),
                 rng.normal(size=12), 1.0)
    assert np.any(lag.sensitivity)
    assert lag.weights(W) is lag.base                 # what it set: kept
    other = W + 1.0
    assert np.array_equal(lag.weights(other), other)  # a revert or a load: rebased
    assert not np.any(lag.sensitivity)


@pytest.mark.parametrize('bad', [{'prior_std': 0.0}, {'window': -1.0},
                                 {'max_lag': float('nan')}])
def test_bad_settings_are_refused(bad):
    settings = {'prior_std': 0.05, 'window': 500.0, 'max_lag': 0.05}
    settings.update(bad)
    with pytest.raises(ValueError, match=next(iter(bad))):
        LagBias(**settings)


def test_a_lag_is_estimated_while_the_tool_is_learned():
    # ur5 trig, tool +0.1 m, n2_only, joint states 4 ms late: from the residuals' level no
    # lag shows while the tool's error dominates, and the filter learns the lagged pairs.
    # (The weights' filter alone: the deformation layer estimates a lag of its own.)
    def run(**online):
        return adapt_experiment(load_robot('ur5'), 'tool:0.1', 'n2_only', 3000, grid='3',
                                learner='trig', eval_every=3000, test_size=300,
                                online=online, **NOISE,
                                motion=Motion('trajectory', stamp_error_ms=4.0))
    beside, level = (run(deformation_layer=False, **online)
                     for online in ({}, {'lag_bias': False}))
    assert beside['residual_lag_ms'] == pytest.approx(4.0, abs=0.5)
    assert beside['mean_mm'] < 0.5 * level['mean_mm']


def test_the_lag_beside_the_weights_is_reported_only_while_it_is_in_use():
    # After a switch to concurrent learning the pairs wait for the residual-level estimate
    # (the weights keep the lag beside them meanwhile), then the chain's weights move
    # without it: the status gives the estimate the concurrent steps use.
    setting = online_setting(load_robot('ur5'), 'tool:0.1', 1900, grid='3', learner='trig',
                             test_size=10, motion=Motion('trajectory', stamp_error_ms=4.0),
                             **NOISE)
    # The weights alone: with the deformation layer both modes estimate the lag beside it.
    online = OnlineLearner(setting.model, deformation_layer=False)
    samples = list(zip(setting.stream, setting.poses, setting.stamps))
    for q, T, stamp in samples[:1500]:
        online.learn(q, T, 'n2_only', stamp=stamp)
    assert online.residual_lag * 1e3 == pytest.approx(4.0, abs=0.5)
    assert online.lag.lag == 0.0
    for q, T, stamp in samples[1500:]:
        online.learn(q, T, 'concurrent', stamp=stamp)
    assert online.counters['updates'] > 1500 + 100
    assert online.residual_lag == online.lag.lag
    assert online.lag.lag * 1e3 == pytest.approx(4.0, abs=1.0)
    assert online.counters['residual_lag_ms'] == pytest.approx(online.lag.lag * 1e3)
