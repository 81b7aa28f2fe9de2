"""Concurrent refits on a worker thread: same corrections, applied late, stale ones dropped."""

from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.background_refit import BackgroundRefit
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.joint_refit import gauss_newton_refit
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


def test_the_correction_is_the_in_place_refit_and_the_model_is_not_touched():
    decomp = _trained()
    q = ROBOT.random_configurations(200, np.random.default_rng(0))
    T = SHIFTED.fk(q)
    before = [c.weights.copy() for c in decomp.chains]
    worker = BackgroundRefit()
    worker.submit(decomp, [0, 1], lambda m: gauss_newton_refit(m, q, T, [0, 1], _ridge(m)),
                  generation=1)
    assert worker.busy()
    corrections = worker.take(1, wait=True)
    assert not worker.busy()
    # The worker refitted a copy: the model is as it was.
    assert all(np.array_equal(b, c.weights) for b, c in zip(before, decomp.chains))
    assert gauss_newton_refit(decomp, q, T, [0, 1], _ridge(decomp))
    for (j, correction), b in zip(corrections, before):
        np.testing.assert_array_equal(b + correction, decomp.chains[j].weights)


def test_a_correction_for_another_generation_is_dropped():
    decomp = _trained()
    worker = BackgroundRefit()
    worker.submit(decomp, [1], lambda m: None, generation=1)
    assert worker.take(2, wait=True) is None
    assert not worker.busy()
    with pytest.raises(RuntimeError, match='in flight'):
        worker.submit(decomp, [1], lambda m: None, generation=2)
        worker.submit(decomp, [1], lambda m: None, generation=2)


def test_background_refits_adapt_as_well_as_refits_in_place():
    """Encoders +5 deg on a trajectory: the corrections, 25 samples late, do as well."""
    q, _ = motion_stream(Motion('trajectory'), ROBOT, 2000, np.random.default_rng(7))
    T = SHIFTED.fk(q)
    q_test = ROBOT.random_configurations(300, np.random.default_rng(8))
    errors = {}
    for background in (False, True):
        decomp = _trained()
        online = OnlineLearner(decomp, background=background)
        for k in range(len(q)):
            online.learn(q[k], T[k], 'concurrent')
            if k % 50 == 24:                # a refit starts at every 50th: done 25 later
                online.wait_refit()
        error = decomp.predict(q_test)[:, :3, 3] - SHIFTED.fk(q_test)[:, :3, 3]
        errors[background] = float(np.mean(np.linalg.norm(error, axis=1)))
    start = 0.055                           # m: the shift before adaptation
    assert errors[False] < start / 2
    assert errors[True] < 1.1 * errors[False], errors
