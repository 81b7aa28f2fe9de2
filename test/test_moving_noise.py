"""How much noisier a moving sample is, estimated from the residuals (core.moving_noise)."""

from kdecomp_ros.core.moving_noise import MovingNoise
from kdecomp_ros.core.online import OnlineLearner
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.experiments.fit_adapt import online_setting
from kdecomp_ros.experiments.motion import Motion
import numpy as np
import pytest


def _fed(slope, samples=3000, ceiling=1.0, seed=0):
    """Feed squared residuals of variance 1e-6 + slope * step / 12 per pose number."""
    rng = np.random.default_rng(seed)
    noise = MovingNoise(ceiling, 2000.0)
    for step in rng.uniform(0.0, 1e-4, size=samples):
        residual = rng.normal(size=12) * np.sqrt(1e-6 + slope * step / 12.0)
        noise.update(step, float(residual @ residual))
    return noise


def test_the_slope_of_the_residuals_on_the_step_is_found():
    assert _fed(0.25).slope == pytest.approx(0.25, rel=0.2)
    assert _fed(0.0).slope < 0.03


def test_the_ceiling_holds_until_enough_is_seen_and_bounds_the_slope():
    assert MovingNoise(1.0, 2000.0).slope == 1.0
    assert _fed(0.25, samples=10).slope == 1.0
    assert _fed(4.0).slope == 1.0


@pytest.mark.parametrize('bad', [{'ceiling': -1.0}, {'window': 0.5}])
def test_bad_settings_are_refused(bad):
    settings = {'ceiling': 1.0, 'window': 2000.0, **bad}
    with pytest.raises(ValueError, match=next(iter(bad))):
        MovingNoise(**settings)


@pytest.mark.parametrize('stamp_ms, moving_noisier', [(0.0, False), (4.0, True)])
def test_a_lag_left_in_the_pairs_makes_moving_samples_noisier(stamp_ms, moving_noisier):
    # ur5 trig, tool +0.1 m, n2_only, trajectory, no stamps given (no lag estimated): with
    # right joint states the moving samples are as good as the ones at rest (0 here); 4 ms
    # left make v 4 ms of pose error, 0.47 sample periods at 117 Hz, of which the filter
    # absorbs part into the map (0.11 here against 0.22).
    setting = online_setting(load_robot('ur5'), 'tool:0.1', 3000, grid='3', learner='trig',
                             test_size=10, motion=Motion('trajectory', stamp_error_ms=stamp_ms),
                             noise_position_mm=0.2, noise_orientation_deg=0.05)
    online = OnlineLearner(setting.model)
    for q, T in zip(setting.stream, setting.poses):
        online.learn(q, T, 'n2_only')
    assert (online.moving_noise.slope > 0.03) == moving_noisier
