"""Deferred concurrent refits (sliced, worker process): same corrections, applied late."""

from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.background_refit import ProcessRefit, RefitJob, SlicedRefit
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.joint_refit import (advance, gauss_newton_refit, gauss_newton_steps,
                                          refit_chains, refit_chains_steps)
from kdecomp_ros.core.online import OnlineLearner
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.experiments.motion import Motion, motion_stream
import numpy as np
import pytest

ROBOT = load_robot('paper5')
SHIFTED = ROBOT.with_encoder_offset(np.radians(5.0))


def _trained():
    decomp = make_decomposition('psom', ROBOT.joint_names, ROBOT.lower, ROBOT.upper, '5')
    fit_offline(decomp, SimulatedArm(ROBOT))
    return decomp


def _ridge(decomp):
    return [np.full(len(c.weights.reshape(-1, 12)), 1e-3) for c in decomp.chains]


def _samples(n=200, seed=0):
    q = ROBOT.random_configurations(n, np.random.default_rng(seed))
    return q, SHIFTED.fk(q)


def _job(decomp, q, T, method=gauss_newton_steps):
    anchors = tuple(c.weights.reshape(-1, 12).copy() for c in decomp.chains)
    return RefitJob(method, q, T, (0, 1), tuple(_ridge(decomp)), anchors, np.ones(len(q)))


def _curved_ridge(decomp):
    """Return the ridge plus each PSOM chain's curvature, as the online refits pull."""
    return [np.diag(r) + 1e-3 * c.roughness() / np.trace(c.roughness()) * len(r)
            for r, c in zip(_ridge(decomp), decomp.chains)]


@pytest.mark.parametrize('ridge', [_ridge, _curved_ridge])
@pytest.mark.parametrize('whole, steps', [(gauss_newton_refit, gauss_newton_steps),
                                          (refit_chains, refit_chains_steps)])
def test_a_sliced_refit_is_the_whole_refit_in_steps_of_a_fraction_of_it(whole, steps, ridge):
    q, T = _samples(300)
    sliced, in_one = _trained(), _trained()
    assert whole(in_one, q, T, [0, 1], ridge(in_one))
    refit = steps(sliced, q, T, [0, 1], ridge(sliced), sliced=True)
    count, (done, result) = 1, advance(refit)
    while not done:
        count, (done, result) = count + 1, advance(refit)
    assert result is True
    assert count > 1 if whole is refit_chains else count > 10
    for a, b in zip(sliced.chains, in_one.chains):
        np.testing.assert_allclose(a.weights, b.weights, rtol=0, atol=1e-9)
    # Whole, the steps never yield: one step ends them.
    assert advance(steps(_trained(), q, T, [0, 1], _ridge(sliced)))[0]


@pytest.mark.parametrize('deferred', [ProcessRefit, SlicedRefit])
def test_the_correction_is_the_in_place_refit_and_the_model_is_not_touched(deferred):
    decomp = _trained()
    q, T = _samples()
    before = [c.weights.copy() for c in decomp.chains]
    worker = deferred()
    try:
        worker.submit(decomp, _job(decomp, q, T), generation=1)
        assert worker.busy()
        if deferred is SlicedRefit:
            assert worker.take(1) is None and worker.busy()      # one slice only
        corrections = worker.take(1, wait=True)
        assert not worker.busy()
    finally:
        worker.close()
    # The refit ran on a copy: the model is as it was.
    assert all(np.array_equal(b, c.weights) for b, c in zip(before, decomp.chains))
    assert gauss_newton_refit(decomp, q, T, [0, 1], _ridge(decomp))
    for (j, correction), b in zip(corrections, before):
        np.testing.assert_allclose(b + correction, decomp.chains[j].weights, rtol=0,
                                   atol=1e-9)


@pytest.mark.parametrize('deferred', [ProcessRefit, SlicedRefit])
def test_a_correction_for_another_generation_is_dropped(deferred):
    decomp = _trained()
    q, T = _samples(50)
    worker = deferred()
    try:
        worker.submit(decomp, _job(decomp, q, T), generation=1)
        with pytest.raises(RuntimeError, match='in flight'):
            worker.submit(decomp, _job(decomp, q, T), generation=2)
        assert worker.take(2, wait=True) is None
        assert not worker.busy()
    finally:
        worker.close()


def test_an_error_in_the_worker_process_is_raised_in_the_learner():
    decomp = _trained()
    q, T = _samples(50)
    worker = ProcessRefit()
    try:
        worker.submit(decomp, _job(decomp, q, T[:10]), generation=1)    # shapes disagree
        with pytest.raises(ValueError):
            worker.take(1, wait=True)
        assert not worker.busy()
    finally:
        worker.close()


def test_deferred_refits_adapt_as_well_as_refits_in_place():
    """Encoders +5 deg on a trajectory: the corrections, applied late, do as well."""
    q, _ = motion_stream(Motion('trajectory'), ROBOT, 2000, np.random.default_rng(7))
    T = SHIFTED.fk(q)
    q_test = ROBOT.random_configurations(300, np.random.default_rng(8))
    errors = {}
    for refits in ('in_place', 'sliced', 'process'):
        decomp = _trained()
        online = OnlineLearner(decomp, refits=refits)
        try:
            for k in range(len(q)):
                online.learn(q[k], T[k], 'concurrent')
                if refits == 'process' and k % 50 == 24:     # a refit starts every 50th
                    online.wait_refit()
        finally:
            online.close()
        error = decomp.predict(q_test)[:, :3, 3] - SHIFTED.fk(q_test)[:, :3, 3]
        errors[refits] = float(np.mean(np.linalg.norm(error, axis=1)))
    start = 0.055                           # m: the shift before adaptation
    assert errors['in_place'] < start / 2
    assert errors['sliced'] < 1.1 * errors['in_place'], errors
    assert errors['process'] < 1.1 * errors['in_place'], errors


def test_a_sliced_refit_longer_than_the_refit_period_is_finished_not_skipped():
    # A refit takes ~20-50 slices, one per learned sample: every 5 samples, each is due
    # while the last is still in flight.
    q, _ = motion_stream(Motion('trajectory'), ROBOT, 300, np.random.default_rng(9))
    T = SHIFTED.fk(q)
    # The weights alone: the deformation layer would take the shift without a refit.
    online = OnlineLearner(_trained(), refits='sliced', refit_every=5,
                           deformation_layer=False)
    for k in range(len(q)):
        online.learn(q[k], T[k], 'concurrent')
    counters = online.counters
    assert counters['refits_skipped'] == 0
    assert counters['refits'] >= counters['updates'] // 5 - 1 > 40, counters


def test_an_unknown_place_for_refits_is_refused():
    with pytest.raises(ValueError, match='refits must be one of'):
        OnlineLearner(_trained(), refits='elsewhere')
