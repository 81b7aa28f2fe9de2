"""The decomposition: chain split, exact composition, eq. 12 Jacobian, K and L forms."""

from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.decomposition import Decomposition, FEW, parse_split, split_chains
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.metrics import summarize
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
import numpy as np
import pytest

from true_kinematics import true_chains


@pytest.mark.parametrize('n, d, sizes', [
    (8, 2, [4, 4]), (5, 2, [3, 2]), (12, 3, [4, 4, 4]), (8, 3, [3, 3, 2]), (9, 4, [3, 2, 2, 2]),
    (7, 1, [7]), (7, 7, [1] * 7),
])
def test_split_by_recursive_ceil_rule(n, d, sizes):
    assert split_chains(n, d) == sizes
    assert max(sizes) == -(-n // d)


def test_split_errors():
    with pytest.raises(ValueError):
        split_chains(4, 5)
    assert parse_split('3,2', 5) == [3, 2]
    for bad in ('3,3', '5,0', 'a,b'):
        with pytest.raises(ValueError):
            parse_split(bad, 5)


@pytest.mark.parametrize('robot_name, sizes', [
    ('paper8', [4, 4]), ('paper12', [4, 4, 4]), ('puma560', [2, 3, 1]), ('ur5', [6])])
def test_true_subchains_compose_to_the_forward_kinematics(robot_name, sizes):
    robot = load_robot(robot_name)
    rng = np.random.default_rng(0)
    reference = robot.random_configurations(1, rng)[0]
    decomp = Decomposition(true_chains(robot, reference, sizes), reference, robot.joint_names)
    q = robot.random_configurations(500, rng)
    assert np.abs(decomp.predict(q) - robot.fk(q)).max() < 1e-9


@pytest.mark.parametrize('variant', ['K', 'L'])
def test_offline_learning_is_exact_at_the_grid_and_accurate_between(variant):
    robot = load_robot('paper5')
    decomp = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, 5,
                                chains=2, variant=variant)
    report = fit_offline(decomp, SimulatedArm(robot))
    assert report.samples_per_chain == [125, 25]
    assert report.samples == 150        # the mid-range reference lies on both grids
    q = robot.random_configurations(300, np.random.default_rng(1))
    assert summarize(decomp.predict(q), robot.fk(q))['mean_mm'] < 0.5


def test_three_chain_l_form_composes():
    robot = load_robot('paper8')
    decomp = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, 4,
                                chains=3, variant='L')
    fit_offline(decomp, SimulatedArm(robot))
    q = robot.random_configurations(300, np.random.default_rng(2))
    assert summarize(decomp.predict(q), robot.fk(q))['mean_mm'] < 5.0


def test_even_grid_costs_one_reference_sample():
    robot = load_robot('paper8')
    decomp = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, 4)
    arm = SimulatedArm(robot)
    report = fit_offline(decomp, arm)
    assert report.reference_samples == 1
    assert report.samples == arm.samples == 513


def test_algorithm2_variant_with_zeta_changing_per_sample():
    robot = load_robot('paper5')
    decomp = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, 5)
    rng = np.random.default_rng(3)
    report = fit_offline(decomp, SimulatedArm(robot),
                         rest_sampler=lambda m: robot.random_configurations(m, rng))
    assert report.samples == 150
    q = robot.random_configurations(300, rng)
    assert summarize(decomp.predict(q), robot.fk(q))['mean_mm'] < 1.0


def test_composed_jacobian_matches_finite_differences():
    robot = load_robot('paper8')
    decomp = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper,
                                '4,3,5,4,3,4,5,3', chains=3)
    fit_offline(decomp, SimulatedArm(robot))
    q = robot.random_configurations(6, np.random.default_rng(4))
    J = decomp.jacobian(q)
    assert J.shape == (6, 8, 4, 4)
    h = 1e-6
    for i in range(8):
        step = np.zeros(8)
        step[i] = h
        fd = (decomp.predict(q + step) - decomp.predict(q - step)) / (2 * h)
        assert np.allclose(J[:, i], fd, atol=1e-6)


def test_learned_jacobian_approaches_the_true_one():
    robot = load_robot('paper8')
    decomp = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, 5)
    fit_offline(decomp, SimulatedArm(robot))
    q = robot.random_configurations(20, np.random.default_rng(5))
    h = 1e-6
    true = np.stack([(robot.fk(q + h * e) - robot.fk(q - h * e)) / (2 * h) for e in np.eye(8)],
                    axis=1)
    error = np.abs(decomp.jacobian(q)[..., :3, 3] - true[..., :3, 3]).max()
    assert error < 0.01 * np.abs(true[..., :3, 3]).max()


@pytest.mark.parametrize('kind, grid', [('psom', 4), ('trig', 3), ('gmm', 4)])
def test_one_configuration_predicts_as_the_batch(kind, grid):
    # One configuration takes the chains' output_one and se3.rigid_product (PSOM and
    # trig; the GMM has none and takes the batch path): the same poses as a batch, the
    # same chain outputs and the same Jacobian.
    robot = load_robot('paper5')
    decomp = make_decomposition(kind, robot.joint_names, robot.lower, robot.upper, grid)
    fit_offline(decomp, SimulatedArm(robot))
    assert decomp._outputs_one == (kind != 'gmm')
    q = robot.random_configurations(50, np.random.default_rng(8))
    one = np.concatenate([decomp.predict(row[None]) for row in q])
    np.testing.assert_allclose(one, decomp.predict(q), rtol=0, atol=1e-12)
    assert not np.allclose(one, np.eye(4))      # trained: not the identity of an untrained map
    outputs = [np.concatenate(o) for o in zip(*(decomp.chain_outputs(row) for row in q))]
    for a, b in zip(outputs, decomp.chain_outputs(q)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    # Up to FEW configurations take the same path row by row.
    for few in range(2, FEW + 1):
        np.testing.assert_allclose(decomp.predict(q[:few]), decomp.predict(q)[:few],
                                   rtol=0, atol=1e-12)
        for a, b in zip(decomp.chain_outputs(q[:few]), decomp.chain_outputs(q)):
            np.testing.assert_allclose(a, b[:few], rtol=0, atol=1e-12)
    # The learning step's Jacobian (eq. 12): chains' jet_one, se3.rigid_product_partials.
    one = np.concatenate([decomp.jacobian(row[None]) for row in q])
    np.testing.assert_allclose(one, decomp.jacobian(q), rtol=0, atol=1e-11)
