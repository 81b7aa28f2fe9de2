"""Trig decomposition from scratch from trajectory motion (core/trig_from_motion.py)."""

from kdecomp_ros.core.arm import add_pose_noise
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.metrics import summarize
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.se3 import invert, matrix_from_pose
from kdecomp_ros.core.trig_from_motion import (_left_multiply, _right_multiply,
                                               fit_trig_from_motion, fix_gauge)
from kdecomp_ros.experiments.motion import Motion, motion_stream
import numpy as np
import pytest

PAPER8 = load_robot('paper8')


def _trajectory_pairs(robot, count, seconds, seed=1):
    """Return `count` (q, pose) pairs taken evenly over `seconds` of trajectory motion."""
    motion = Motion(kind='trajectory')          # a new target every 1.5 s, 1 rad/s, 117 Hz
    total = int(seconds * motion.sample_hz)
    _, q = motion_stream(motion, robot, total, np.random.default_rng(seed))
    q = q[np.linspace(0, total - 1, count).round().astype(int)]
    return q, robot.fk(q)


def _untrained(robot, split):
    return make_decomposition('trig', robot.joint_names, robot.lower, robot.upper, '3',
                              split=split)


def test_paper8_from_400_pairs_of_three_minutes_of_motion_is_exact():
    q, T = _trajectory_pairs(PAPER8, 400, 180.0)
    model = _untrained(PAPER8, [4, 4])
    passes, converged = fit_trig_from_motion(model, q, T)
    assert converged
    q_test = PAPER8.random_configurations(1000, np.random.default_rng(0))
    assert summarize(model.predict(q_test), PAPER8.fk(q_test))['mean_mm'] < 0.01
    # The gauge is the decomposition's: chain 2 is the identity at its reference.
    N2 = model.chain_outputs(model.reference[None])[1][0]
    assert np.allclose(N2, np.eye(4), atol=1e-9)


def test_paper8_with_pose_noise_from_2000_pairs_of_three_minutes_of_motion():
    # 1 mm per axis / 0.5 deg pose noise: the chains fitted directly (81 features each)
    # gave 3.1 mm here; through one chain per joint 0.37 mm (seeds 2, 3: 0.33, 0.32 mm).
    q, T = _trajectory_pairs(PAPER8, 2000, 180.0)
    T = add_pose_noise(T, 1e-3, np.radians(0.5), np.random.default_rng(101))
    model = _untrained(PAPER8, [4, 4])
    _, converged = fit_trig_from_motion(model, q, T)
    assert converged
    q_test = PAPER8.random_configurations(1000, np.random.default_rng(0))
    assert summarize(model.predict(q_test), PAPER8.fk(q_test))['mean_mm'] <= 0.6


def test_any_split_is_exact_even_from_fewer_pairs_than_a_chain_has_features():
    # The fit goes through one chain per joint whatever the split, so a single chain of 5
    # joints (243 features) is determined by 150 pairs, 12 numbers each.
    robot = load_robot('paper5')
    q, T = _trajectory_pairs(robot, 150, 60.0)
    q_test = robot.random_configurations(200, np.random.default_rng(2))
    for split in ([5], [3, 2], [1] * 5):
        model = _untrained(robot, split)
        fit_trig_from_motion(model, q, T)
        assert summarize(model.predict(q_test), robot.fk(q_test))['mean_mm'] < 1e-6, split


def test_fix_gauge_moves_a_rigid_transform_between_chains_and_keeps_the_model():
    robot = load_robot('paper5')
    q, T = _trajectory_pairs(robot, 300, 60.0)
    model = _untrained(robot, [3, 2])
    fit_trig_from_motion(model, q, T)
    q_test = robot.random_configurations(50, np.random.default_rng(2))
    before = model.predict(q_test)
    # Another gauge: N1 G and G^-1 N2 compose to the same poses.
    quaternion = np.array([0.2, -0.1, 0.3, 0.9])
    G = matrix_from_pose([0.1, -0.2, 0.05], quaternion / np.linalg.norm(quaternion))
    _right_multiply(model.chains[0], G)
    _left_multiply(model.chains[1], invert(G))
    assert np.allclose(model.predict(q_test), before, atol=1e-9)
    assert not np.allclose(model.chain_outputs(model.reference[None])[1][0], np.eye(4))
    fix_gauge(model)
    assert np.allclose(model.predict(q_test), before, atol=1e-9)
    N2 = model.chain_outputs(model.reference[None])[1][0]
    assert np.allclose(N2, np.eye(4), atol=1e-9)


def test_motion_that_leaves_a_joint_still_is_refused():
    robot = load_robot('paper5')
    q, _ = _trajectory_pairs(robot, 300, 60.0)
    q[:, 4] = robot.lower[4]                      # the last joint never moves
    with pytest.raises(ValueError, match='do not determine'):
        fit_trig_from_motion(_untrained(robot, [3, 2]), q, robot.fk(q))
