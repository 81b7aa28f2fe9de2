"""Inverse kinematics on learned models: residuals, true errors, joint limits, bad goals."""

from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.ik import solve_ik
from kdecomp_ros.core.metrics import pose_errors
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.se3 import translation
from kdecomp_ros.core.training import fit_offline
import numpy as np
import pytest


@pytest.fixture(scope='module')
def paper8():
    return load_robot('paper8')


def _model(robot, kind, grid):
    model = make_decomposition(kind, robot.joint_names, robot.lower, robot.upper, grid)
    fit_offline(model, SimulatedArm(robot))
    return model


@pytest.fixture(scope='module')
def trig8(paper8):
    return _model(paper8, 'trig', 3)


def _solve_all(model, robot, count, seed, **kw):
    rng = np.random.default_rng(seed)
    goals = robot.fk(robot.random_configurations(count, rng))
    results = [solve_ik(model, T, robot.lower, robot.upper, rng=rng, **kw) for T in goals]
    return goals, results


def test_reachable_goals_on_the_exact_model(trig8, paper8):
    goals, results = _solve_all(trig8, paper8, 20, 0)
    q = np.array([r.q for r in results])
    assert all(r.converged for r in results)
    assert max(r.position_residual_m for r in results) <= 1e-6
    assert max(r.orientation_residual_rad for r in results) <= 1e-5
    assert np.all(q >= paper8.lower) and np.all(q <= paper8.upper)
    # The trig model is exact, so the model residual is the true error on the robot.
    pos_mm, rot_deg = pose_errors(paper8.fk(q), goals)
    assert pos_mm.max() < 1e-2 and rot_deg.max() < 1e-2


def test_psom_model_true_error_is_the_model_error(paper8):
    model = _model(paper8, 'psom', 5)
    goals, results = _solve_all(model, paper8, 10, 1)
    assert all(r.converged for r in results)
    pos_mm, _ = pose_errors(paper8.fk(np.array([r.q for r in results])), goals)
    # PSOM grid 5 has a 0.23 mm mean FK error; IK on it inherits that, not more.
    assert 1e-3 < pos_mm.mean() < 2.0


def test_position_only_goals(trig8, paper8):
    goals, results = _solve_all(trig8, paper8, 5, 2, orientation_weight=0.0)
    assert all(r.converged for r in results)
    q = np.array([r.q for r in results])
    dist = np.linalg.norm(paper8.fk(q)[:, :3, 3] - goals[:, :3, 3], axis=1)
    assert dist.max() <= 1e-6


def test_unreachable_goal_returns_best_effort_inside_limits(trig8, paper8):
    far = translation([5.0, 0.0, 0.0])
    result = solve_ik(trig8, far, paper8.lower, paper8.upper, restarts=4,
                      rng=np.random.default_rng(3), max_iterations=50)
    assert not result.converged
    assert np.all(result.q >= paper8.lower) and np.all(result.q <= paper8.upper)
    reach = np.linalg.norm(paper8.fk(result.q)[:3, 3] - far[:3, 3])
    assert result.position_residual_m == pytest.approx(reach, rel=1e-6)
    assert 3.0 < result.position_residual_m < 5.0


def test_goal_outside_the_joint_limits_stays_inside_them(trig8, paper8):
    # A pose the arm reaches only with joint 1 beyond its upper limit.
    q_out = np.zeros(paper8.n)
    q_out[0] = paper8.upper[0] + 0.3
    goal = paper8.fk(q_out)
    result = solve_ik(trig8, goal, paper8.lower, paper8.upper, restarts=4,
                      rng=np.random.default_rng(4))
    assert np.all(result.q >= paper8.lower) and np.all(result.q <= paper8.upper)
    assert result.position_residual_m > 1e-4


def test_bad_goals_are_refused(trig8, paper8):
    with pytest.raises(ValueError, match='4x4'):
        solve_ik(trig8, np.eye(3), paper8.lower, paper8.upper)
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match='finite'):
        solve_ik(trig8, bad, paper8.lower, paper8.upper)
