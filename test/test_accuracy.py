"""The accuracy the core must show (issue 2), on seeded 1000-point test sets."""

from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.gmm import GMMLearner
from kdecomp_ros.core.metrics import summarize
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.se3 import gram_schmidt
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.experiments.fit_adapt import fit_experiment
import numpy as np
import pytest


@pytest.fixture(scope='module')
def paper8():
    return load_robot('paper8')


@pytest.mark.parametrize('grid, low, high, samples', [
    (3, 27, 60, 162), (4, 2.8, 6.3, 513), (5, 0.2, 0.45, 1250)])
def test_paper8_two_chain_psom_matches_table_1(paper8, grid, low, high, samples):
    result = fit_experiment(paper8, 'psom', grid, chains=2, seed=0)
    assert low <= result['mean_mm'] <= high
    # Honest count: the two chain grids plus at most one extra reference pose.
    assert result['samples'] == samples
    assert sum(result['samples_per_chain']) == 2 * grid ** 4


def test_single_psom_needs_the_square_of_the_samples(paper8):
    single = fit_experiment(paper8, 'psom', 4, chains=1, seed=0)
    double = fit_experiment(paper8, 'psom', 4, chains=2, seed=0)
    assert single['samples'] == 65536
    assert single['mean_mm'] <= 1.5 * double['mean_mm']
    assert double['mean_mm'] <= 1.5 * single['mean_mm']


def test_paper12_recursive_three_chains():
    robot = load_robot('paper12')
    fine = fit_experiment(robot, 'psom', 5, chains=3, seed=0)
    assert fine['split'] == [4, 4, 4]
    assert fine['samples'] <= 1876 and fine['mean_mm'] <= 0.8
    coarse = fit_experiment(robot, 'psom', 4, chains=3, seed=0)
    assert coarse['mean_mm'] <= 15.0


@pytest.mark.parametrize('grid', [4, 5])
def test_two_chain_gmm_beats_single_gmm_at_equal_samples(grid):
    robot = load_robot('paper8_gmm')
    rng = np.random.default_rng(0)
    q_test = robot.random_configurations(1000, rng)
    T_test = robot.fk(q_test)
    decomp = make_decomposition('gmm', robot.joint_names, robot.lower, robot.upper, grid,
                                chains=2, seed=0)
    samples = fit_offline(decomp, SimulatedArm(robot)).samples
    assert samples in (2 * grid ** 4, 2 * grid ** 4 + 1)     # 512 (+1) and 1250
    # No 8-joint grid has 512 or 1250 nodes, so the single GMM gets as many random samples,
    # and 32 components: better for it than the default rule here, and EM stays quick.
    single = GMMLearner(robot.lower, robot.upper, [1] * 8, components=32, seed=0)
    q_train = robot.random_configurations(samples, np.random.default_rng(1))
    single.fit(q_train, robot.fk(q_train))
    single_error = summarize(gram_schmidt(single.predict(q_test)), T_test)['mean_mm']
    decomp_error = summarize(decomp.predict(q_test), T_test)['mean_mm']
    assert decomp_error < single_error
