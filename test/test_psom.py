"""PSOM: interpolation, analytic derivative, NLMS online learning."""

from kdecomp_ros.core.grid import grid_nodes
from kdecomp_ros.core.psom import coarse_chains, lagrange_basis, PSOM, REVOLUTE_TOLERANCE
from kdecomp_ros.core.robot import load_robot
import numpy as np
import pytest


@pytest.mark.parametrize('spacing', ['chebyshev', 'equidistant'])
@pytest.mark.parametrize('count', [1, 2, 3, 4, 7])
def test_grid_nodes(spacing, count):
    nodes = grid_nodes(-1.0, 3.0, count, spacing)
    assert len(nodes) == count
    assert np.all(np.diff(nodes) > 0)
    assert nodes.min() >= -1.0 and nodes.max() <= 3.0
    if count % 2:
        assert nodes[count // 2] == 1.0
    if spacing == 'equidistant' and count > 1:
        assert nodes[0] == -1.0 and nodes[-1] == 3.0


def test_lagrange_basis_is_partition_of_unity_and_interpolates():
    nodes = grid_nodes(-1, 1, 5, 'chebyshev')
    x = np.linspace(-1, 1, 33)
    B = lagrange_basis(nodes, x)
    assert np.allclose(B.sum(axis=1), 1.0)
    assert np.allclose(lagrange_basis(nodes, nodes), np.eye(5), atol=1e-12)


def _trained(grid, spacing='chebyshev'):
    robot = load_robot('paper5')
    psom = PSOM(robot.lower[:3], robot.upper[:3], grid, spacing)
    q = psom.training_inputs()
    full = np.zeros((len(q), 5))
    full[:, :3] = q
    psom.fit(q, robot.fk(full))
    return robot, psom


def test_mixed_grid_reproduces_nodes_and_contracts_in_batches(monkeypatch):
    robot, psom = _trained([2, 3, 5])
    q = psom.training_inputs()
    full = np.zeros((len(q), 5))
    full[:, :3] = q
    assert np.allclose(psom.predict(q), robot.fk(full), atol=1e-12)
    x = np.random.default_rng(0).uniform(psom.lower, psom.upper, size=(40, 3))
    whole = psom.predict(x)
    # Tiny batches must give the same answer as one big contraction.
    monkeypatch.setattr('kdecomp_ros.core.psom._BATCH_ELEMENTS', 16)
    assert np.allclose(psom.predict(x), whole, atol=1e-12)
    one_by_one = np.stack([psom.predict(xi[None])[0] for xi in x])
    assert np.allclose(one_by_one, whole, atol=1e-12)


def _reference_predict(psom, x):
    """Evaluate the PSOM by its definition: sum over nodes of prod_j L_j(x_j) times w."""
    bases = [lagrange_basis(nodes, x[:, j]) for j, nodes in enumerate(psom.nodes)]
    letters = 'abcdefghij'[:len(bases)]
    spec = ','.join(f'n{c}' for c in letters) + f',{letters}k->nk'
    return np.einsum(spec, *bases, psom.weights).reshape(-1, 3, 4)


@pytest.mark.parametrize('grid', [[5, 5, 5], [2, 3, 5], [1, 4, 2], [6]])
def test_fast_evaluation_equals_the_definition(grid, monkeypatch):
    """The batched and the one-configuration paths equal the plain formula to 1e-12."""
    robot = load_robot('paper5')
    k = len(grid)
    psom = PSOM(robot.lower[:k], robot.upper[:k], grid)
    psom.weights = np.random.default_rng(5).normal(size=psom.weights.shape)
    x = np.random.default_rng(6).uniform(psom.lower, psom.upper, size=(300, k))
    x[0] = psom.training_inputs()[-1]          # exactly on a node as well
    want = _reference_predict(psom, x)
    assert np.abs(psom.predict(x)[:, :3] - want).max() < 1e-12
    one_by_one = np.stack([psom.predict(xi[None])[0] for xi in x[:30]])
    assert np.abs(one_by_one[:, :3] - want[:30]).max() < 1e-12
    monkeypatch.setattr('kdecomp_ros.core.psom._BATCH_ELEMENTS', 64)   # many small batches
    assert np.abs(psom.predict(x)[:, :3] - want).max() < 1e-12


def test_derivative_matches_finite_differences():
    _, psom = _trained([4, 3, 5])
    x = np.random.default_rng(1).uniform(psom.lower, psom.upper, size=(10, 3))
    x[0] = psom.training_inputs()[7]    # exactly on a node as well
    analytic = psom.derivative(x)
    h = 1e-6
    for j in range(3):
        step = np.zeros(3)
        step[j] = h
        fd = (psom.predict(x + step) - psom.predict(x - step)) / (2 * h)
        assert np.allclose(analytic[:, j], fd, atol=1e-7)


def test_interpolation_error_shrinks_with_grid():
    robot = load_robot('paper5')
    x = np.random.default_rng(2).uniform(robot.lower[:3], robot.upper[:3], size=(200, 3))
    full = np.zeros((200, 5))
    full[:, :3] = x
    errors = []
    for g in (2, 3, 4, 5):
        _, psom = _trained([g] * 3)
        errors.append(np.abs(psom.predict(x)[:, :3, 3] - robot.fk(full)[:, :3, 3]).max())
    assert all(b < a / 3 for a, b in zip(errors, errors[1:]))


@pytest.mark.parametrize('rate', [1.0, 0.5, 0.1])
def test_nlms_moves_output_by_the_rate(rate):
    _, psom = _trained([3, 4, 5])
    rng = np.random.default_rng(3)
    q = rng.uniform(psom.lower, psom.upper)
    target = np.eye(4)
    target[:3, 3] = [1.0, -2.0, 0.5]
    before = psom.predict(q[None])[0]
    psom.learn(q, target, rate)
    after = psom.predict(q[None])[0]
    # Normalised rule: the output moves exactly the fraction `rate` towards the sample.
    assert np.allclose(after[:3], before[:3] + rate * (target[:3] - before[:3]), atol=1e-10)


def test_fit_rejects_inputs_off_the_grid():
    _, psom = _trained([3, 3, 3])
    q = psom.training_inputs()
    with pytest.raises(ValueError, match='not on the grid'):
        psom.fit(q + 0.01, np.broadcast_to(np.eye(4), (len(q), 4, 4)))
    with pytest.raises(ValueError, match='nodes covered'):
        psom.fit(q[:-1], np.broadcast_to(np.eye(4), (len(q) - 1, 4, 4)))


def test_arrays_round_trip():
    _, psom = _trained([2, 3, 4], 'equidistant')
    clone = PSOM.from_arrays(psom.to_arrays())
    x = np.random.default_rng(4).uniform(psom.lower, psom.upper, size=(5, 3))
    assert np.array_equal(clone.predict(x), psom.predict(x))
    arrays = psom.to_arrays()
    arrays['weights'] = arrays['weights'][:1]
    with pytest.raises(ValueError, match='shape'):
        PSOM.from_arrays(arrays)


def test_roughness_is_the_mean_squared_curvature_along_each_joint():
    """w^T R w = mean over the box of sum_j (d^2 y / dq_j^2)^2, exactly; 0 when linear."""
    psom = PSOM([-1.0, -2.0], [2.0, 1.0], [5, 4])
    x = psom.training_inputs()
    R = psom.roughness()
    cubic = x[:, 0] ** 2 + 3.0 * x[:, 1] ** 3
    # d2/dq0^2 = 2; d2/dq1^2 = 18 q1, whose square has mean 324 E[q1^2] = 324 on [-2, 1].
    assert cubic @ R @ cubic == pytest.approx(4.0 + 324.0, rel=1e-9)
    bilinear = 2.0 * x[:, 0] - x[:, 1] + x[:, 0] * x[:, 1]
    assert abs(bilinear @ R @ bilinear) < 1e-9
    np.testing.assert_allclose(R, R.T, atol=1e-12)


def test_the_revolute_misfit_tells_nodes_too_few_for_the_range():
    # 5 nodes hold cos/sin to 2e-4 over pi / 2, not over 2 pi (0.12 off).
    narrow = PSOM([-np.pi / 4] * 2, [np.pi / 4] * 2, [5, 5])
    wide = PSOM([-np.pi, -np.pi / 4], [np.pi, np.pi / 4], [5, 5])
    assert narrow.revolute_misfit() < 1e-3
    assert wide.revolute_misfit() == pytest.approx(0.12, abs=0.01)
    assert coarse_chains([narrow, wide]) == [(1, wide.revolute_misfit())]
    assert PSOM([-np.pi] * 2, [np.pi] * 2, [9, 9]).revolute_misfit() < REVOLUTE_TOLERANCE
