"""Joint least-squares refit of the learning chains (concurrent learning on trajectories)."""

from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.decomposition import compose
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.joint_refit import gauss_newton_refit, refit_chains
from kdecomp_ros.core.learner import flatten_poses
from kdecomp_ros.core.metrics import pose_errors
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
import numpy as np
import pytest
from scipy.linalg import block_diag

ROBOT = load_robot('paper5')


def _trained(learner: str, grid: str):
    decomp = make_decomposition(learner, ROBOT.joint_names, ROBOT.lower, ROBOT.upper, grid)
    fit_offline(decomp, SimulatedArm(ROBOT))
    return decomp


def _ridge(decomp, value: float):
    return [np.full(len(c.weights.reshape(-1, 12)), value) for c in decomp.chains]


def _error_mm(decomp, q, T) -> float:
    return float(pose_errors(decomp.predict(q), T)[0].mean())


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


def _raw(decomp, q):
    return compose([c.predict(q[:, s]) for c, s in zip(decomp.chains, decomp.slices)])


def _pull(size: int, kind: str) -> np.ndarray:
    """Return a ridge of `size` weights: a diagonal (size,) or a positive matrix."""
    diagonal = np.linspace(1e-3, 3e-3, size)
    if kind == 'diagonal':
        return diagonal
    B = np.random.default_rng(size).normal(0.0, 1e-2, (size, size))
    return np.diag(diagonal) + B @ B.T


@pytest.mark.parametrize('pull', ['diagonal', 'matrix'])
@pytest.mark.parametrize('chains', [[0, 1], [0], [1]])
def test_gauss_newton_takes_the_step_of_the_dense_normal_equations(chains, pull):
    """The step equals the dense (J^T W J + ridge) step, J by differences of the raw pose."""
    decomp = _trained('psom', '3')
    q = ROBOT.random_configurations(60, np.random.default_rng(5))
    T = ROBOT.with_encoder_offset(np.radians(3.0)).fk(q)
    rows = np.random.default_rng(6).uniform(0.5, 2.0, len(q))
    ridge = [_pull(len(decomp.chains[j].weights.reshape(-1, 12)), pull) for j in chains]
    anchors = [decomp.chains[j].weights.reshape(-1, 12) + 1e-3 for j in chains]
    start = [decomp.chains[j].weights.copy() for j in chains]
    base = flatten_poses(_raw(decomp, q))
    columns = []
    for j in chains:
        flat = decomp.chains[j].weights.reshape(-1)
        for k in range(len(flat)):
            flat[k] += 1.0       # the raw pose is linear in each chain's weights
            columns.append((flatten_poses(_raw(decomp, q)) - base).ravel())
            flat[k] -= 1.0
    J = np.array(columns).T
    W = np.repeat(rows, 12)
    R = block_diag(*[np.kron(r if r.ndim == 2 else np.diag(r), np.eye(12)) for r in ridge])
    offset = np.concatenate([(s.reshape(-1, 12) - a).ravel() for s, a in zip(start, anchors)])
    expected = np.linalg.solve(J.T @ (W[:, None] * J) + R,
                               J.T @ (W * (flatten_poses(T) - base).ravel()) - R @ offset)
    assert gauss_newton_refit(decomp, q, T, chains, ridge, anchors=anchors, weights=rows)
    step = np.concatenate([(decomp.chains[j].weights - s).ravel()
                           for j, s in zip(chains, start)])
    np.testing.assert_allclose(step, expected, rtol=1e-6, atol=1e-9 * np.abs(expected).max())
