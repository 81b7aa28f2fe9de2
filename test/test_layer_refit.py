"""The deformation layer's refit in slices: the same sums, and no learn call holds a window."""

from kdecomp_ros.core import layer_refit
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.deformation_layer import DeformationLayer
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.joint_refit import advance, run_steps
from kdecomp_ros.core.online import OnlineLearner
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.experiments.motion import Motion, motion_stream
import numpy as np
import pytest

ROBOT = load_robot('paper5')
SHIFTED = ROBOT.with_encoder_offset(np.radians(5.0))


def _trained(kind='trig', grid='3'):
    decomp = make_decomposition(kind, ROBOT.joint_names, ROBOT.lower, ROBOT.upper, grid)
    fit_offline(decomp, SimulatedArm(ROBOT))
    return decomp


def _steps(decomp, layer, n, with_lag):
    rng = np.random.default_rng(3)
    q, _ = motion_stream(Motion('trajectory'), ROBOT, n, rng)
    rate = rng.normal(size=q.shape)
    rate[::7] = 0.0                         # samples without a joints' rate: no velocity
    index = layer.parameters([0, 1])
    prior = np.append(layer.prior[index], layer.prior[layer.lag])[:len(index) + with_lag]
    precision = rng.uniform(0.5, 2.0, size=(n, 12))
    return layer_refit.layer_refit_steps(decomp, layer, q, SHIFTED.fk(q), precision, rate,
                                         index, 0.004, with_lag, prior)


@pytest.mark.parametrize('with_lag', [False, True])
def test_the_refit_summed_in_slices_is_the_refit_summed_at_once(monkeypatch, with_lag):
    decomp = _trained()
    layer = DeformationLayer(decomp, 0.1, 0.05)
    n = 3 * layer_refit.SLICE + 5
    steps, slices, (done, sliced) = _steps(decomp, layer, n, with_lag), 0, (False, None)
    while not done:
        done, sliced = advance(steps)
        slices += not done
    assert slices == 4 and sliced.rows == 12 * n
    monkeypatch.setattr(layer_refit, 'SLICE', n)
    whole = run_steps(_steps(decomp, layer, n, with_lag))
    for name in ('information', 'gradient', 'gram', 'squared_error'):
        a, b = getattr(sliced, name), getattr(whole, name)
        # Entries that cancel to ~0 differ by the sums' order: to 1e-12 of the largest.
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12 * np.max(np.abs(b)),
                                   err_msg=name)
    free = np.eye(len(whole.gradient))
    np.testing.assert_allclose(sliced.step(free), whole.step(free), rtol=1e-9)


@pytest.mark.parametrize('refits', ['sliced', 'in_place'])
def test_a_sliced_layer_refit_holds_no_learn_call_for_more_than_a_slice(refits):
    """paper5, encoders +5 deg on a trajectory: each call sums at most one slice."""
    q, _ = motion_stream(Motion('trajectory'), ROBOT, 1200, np.random.default_rng(5))
    T = SHIFTED.fk(q)
    online = OnlineLearner(_trained(), refits=refits)
    evaluated, jacobian = [], online.layer.jacobian

    def recorded(decomp, q, outputs, index):
        evaluated.append(len(q))
        return jacobian(decomp, q, outputs, index)

    online.layer.jacobian = recorded
    largest = 0
    for k in range(len(q)):
        evaluated.clear()
        online.learn(q[k], T[k], 'concurrent')
        largest = max(largest, sum(evaluated))
    assert online.counters['shifts'] == 1 and online.counters['layer_refits'] >= 10
    if refits == 'sliced':
        assert largest == layer_refit.SLICE + 1      # and the sample's own step
    else:
        assert largest > 4 * layer_refit.SLICE       # a window of ~1,000 samples at once
    error = online.decomp.predict(q[-200:])[:, :3, 3] - T[-200:, :3, 3]
    assert np.mean(np.linalg.norm(error, axis=1)) < 1e-3


def test_a_layer_refit_in_flight_is_dropped_when_the_model_is_reset():
    q, _ = motion_stream(Motion('trajectory'), ROBOT, 400, np.random.default_rng(6))
    T = SHIFTED.fk(q)
    online = OnlineLearner(_trained(), refits='sliced')
    k = 0
    while online._layer_refit is None:
        online.learn(q[k], T[k], 'concurrent')
        k += 1
    refits = online.counters['layer_refits']
    online.reset()
    weights = [c.weights.copy() for c in online.decomp.chains]
    online.wait_refit()
    assert online._layer_refit is None and online.counters['layer_refits'] == refits
    for c, W in zip(online.decomp.chains, weights):
        np.testing.assert_array_equal(c.weights, W)
