"""One offline recipe per learner: seeded, inside the joint ranges, short moves, = kdecomp fit."""

import json

from kdecomp_ros.cli.main import main
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.recipes import (nearest_neighbour_order, recipe_rng, RecordingArm,
                                      ShortMovesArm, train_offline)
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.experiments.fit_adapt import evaluate, evaluation_set
import numpy as np
import pytest

NOISE_MM, NOISE_DEG = 1.0, 0.5


def _trained(robot, learner, grid, seed, noise=True):
    decomp = make_decomposition(learner, robot.joint_names, robot.lower, robot.upper, grid)
    position, orientation = (NOISE_MM / 1000.0, np.radians(NOISE_DEG)) if noise else (0, 0)
    arm = SimulatedArm(robot, position, orientation, np.random.default_rng(seed + 1))
    report = train_offline(decomp, arm, recipe_rng(seed))
    return decomp, report


@pytest.mark.parametrize('learner', ['psom', 'trig'])
def test_same_seed_same_model(learner):
    robot = load_robot('paper5')
    first, _ = _trained(robot, learner, 3, seed=4)
    second, _ = _trained(robot, learner, 3, seed=4)
    for a, b in zip(first.chains, second.chains):
        for key, value in a.to_arrays().items():
            np.testing.assert_array_equal(value, b.to_arrays()[key], err_msg=key)


def test_trig_depends_on_the_seed():
    # The trig recipe's random configurations (and so its model) follow the generator.
    robot = load_robot('paper5')
    a, _ = _trained(robot, 'trig', 3, seed=0)
    b, _ = _trained(robot, 'trig', 3, seed=1)
    assert not np.allclose(a.chains[0].weights, b.chains[0].weights)


@pytest.mark.parametrize('learner, grid', [('psom', '4'), ('trig', '3')])
def test_kdecomp_fit_is_the_recipe_on_a_simulated_arm(capsys, learner, grid):
    robot, seed = load_robot('paper5'), 3
    code = main(['fit', '--robot', 'paper5', '--learner', learner, '--grid', grid,
                 '--seed', str(seed), '--noise-position-mm', str(NOISE_MM),
                 '--noise-orientation-deg', str(NOISE_DEG), '--json'])
    cli = json.loads(capsys.readouterr().out)
    assert code == 0
    decomp, report = _trained(robot, learner, grid, seed)
    mine = evaluate(decomp, *evaluation_set(robot, robot, cli['test_size'], seed))
    assert report.samples == cli['samples']
    assert abs(mine['mean_mm'] - cli['mean_mm']) < 1e-6
    assert mine['mean_mm'] > 1e-3          # noisy poses: a real, non-trivial error to match


def test_trig_visits_configurations_inside_the_ranges_along_short_moves():
    robot = load_robot('paper8')
    decomp = make_decomposition('trig', robot.joint_names, robot.lower, robot.upper, 4)
    spy = RecordingArm(SimulatedArm(robot))
    train_offline(decomp, spy, recipe_rng(0))
    q, T = spy.observations()
    assert len(q) == 2 * 4 ** 4
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
    # Chain 2's sweep moves the leading joints to random configurations, not the reference.
    sweep2 = q[4 ** 4:]
    assert np.all(np.ptp(sweep2[:, :4], axis=0) > 0.5 * (robot.upper - robot.lower)[:4])
    np.testing.assert_allclose(T, robot.fk(q), atol=1e-12)
    # Visited in nearest-neighbour order: far shorter than the same points in random order.
    path = np.sum(np.linalg.norm(np.diff(sweep2, axis=0), axis=1))
    shuffled = np.random.default_rng(0).permutation(sweep2)
    assert path < 0.5 * np.sum(np.linalg.norm(np.diff(shuffled, axis=0), axis=1))


def test_short_moves_arm_returns_poses_in_the_order_asked():
    robot = load_robot('paper5')
    q = robot.random_configurations(50, np.random.default_rng(1))
    spy = RecordingArm(SimulatedArm(robot))
    T = ShortMovesArm(spy, robot.lower).observe(q)
    visited, _ = spy.observations()
    np.testing.assert_allclose(T, robot.fk(q), atol=1e-12)
    assert sorted(map(tuple, visited)) == sorted(map(tuple, q))
    assert not np.array_equal(visited, q)


def test_nearest_neighbour_order_is_a_greedy_permutation():
    points = np.array([[0.0], [10.0], [1.0], [3.0]])
    assert list(nearest_neighbour_order(points, np.array([2.4]))) == [3, 2, 0, 1]
