"""Joint least-squares refit of the learning chains (concurrent learning on trajectories)."""

from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.joint_refit import gauss_newton_refit, refit_chains
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
import numpy as np
import pytest

ROBOT = load_robot('paper5')


def _trained(learner: str, grid: str):
    decomp = make_decomposition(learner, ROBOT.joint_names, ROBOT.lower, ROBOT.upper, grid)
    fit_offline(decomp, SimulatedArm(ROBOT))
    return decomp


def _ridge(decomp, value: float):
    return [np.full(len(c.weights.reshape(-1, 12)), value) for c in decomp.chains]


def _error_mm(decomp, q, T) -> float:
    return 1000.0 * float(np.mean(np.linalg.norm(decomp.predict(q)[:, :3, 3] - T[:, :3, 3],
                                                 axis=1)))


def test_refit_lowers_the_error_of_a_deformed_robot_where_it_has_samples():
    decomp = _trained('trig', '3')
    deformed = ROBOT.with_encoder_offset(np.radians(2.0))
    q = ROBOT.random_configurations(300, np.random.default_rng(0))
    T = deformed.fk(q)
    before = _error_mm(decomp, q, T)
    for _ in range(3):
        assert refit_chains(decomp, q, T, [0, 1], _ridge(decomp, 1e-6))
    assert _error_mm(decomp, q, T) < 0.5 * before
    assert all(np.all(np.isfinite(c.weights)) for c in decomp.chains)


def test_a_strong_ridge_keeps_the_model_and_only_learning_chains_change():
    decomp = _trained('psom', '5')
    q = ROBOT.random_configurations(50, np.random.default_rng(1))
    T = ROBOT.with_tool([0.05, 0.0, 0.0]).fk(q)
    before = [c.weights.copy() for c in decomp.chains]
    assert refit_chains(decomp, q, T, [1], _ridge(decomp, 1e12)[1:])
    np.testing.assert_array_equal(decomp.chains[0].weights, before[0])
    np.testing.assert_allclose(decomp.chains[1].weights, before[1], atol=1e-6)


@pytest.mark.parametrize('refit, count, seed, bad', [
    (refit_chains, 20, 2, (3, 0, 3)), (gauss_newton_refit, 30, 4, (5, 1, 3))])
def test_a_refit_that_cannot_improve_the_model_leaves_it_unchanged(refit, count, seed, bad):
    """A non-finite pose: alternating least squares and Gauss-Newton both keep the model."""
    decomp = _trained('trig', '3')
    q = ROBOT.random_configurations(count, np.random.default_rng(seed))
    T = ROBOT.fk(q)
    T[bad] = np.nan
    before = [c.weights.copy() for c in decomp.chains]
    assert not refit(decomp, q, T, [0, 1], _ridge(decomp, 1e-6))
    for b, c in zip(before, decomp.chains):
        np.testing.assert_array_equal(c.weights, b)


def test_gauss_newton_moves_both_chains_at_once_towards_a_deformed_robot():
    deformed = ROBOT.with_encoder_offset(np.radians(5.0))
    q = ROBOT.random_configurations(400, np.random.default_rng(3))
    T = deformed.fk(q)
    decomp = _trained('trig', '3')
    before = [c.weights.copy() for c in decomp.chains]
    start = _error_mm(decomp, q, T)
    assert gauss_newton_refit(decomp, q, T, [0, 1], _ridge(decomp, 1e-6))
    # One joint step takes the 5 deg encoder shift (55 mm) to a few per cent of it, and
    # both chains moved.
    assert _error_mm(decomp, q, T) < 0.05 * start
    assert all(not np.allclose(b, c.weights) for b, c in zip(before, decomp.chains))
    assert all(np.all(np.isfinite(c.weights)) for c in decomp.chains)
