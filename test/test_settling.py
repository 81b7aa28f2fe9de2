"""Settled observations, the stale-tracker conditions and the grid's visiting order."""

from kdecomp_ros.calibration.settling import (correct_to_node, mean_pose, SettleConfig,
                                              SettleDetector)
from kdecomp_ros.calibration.stale_tracker import StaleTracker
from kdecomp_ros.core.grid_order import serpentine_order
from kdecomp_ros.core.metrics import pose_errors
from kdecomp_ros.core.psom import PSOM
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.se3 import random_rotations
import numpy as np
import pytest

MS = 1_000_000
ROBOT = load_robot('puma560')


def numeric_derivative(robot, q, step=1e-6):
    """Return dT/dq (n, 4, 4) of a robot's kinematics at q by central differences."""
    eye = np.eye(robot.n) * step
    return (robot.fk(q + eye) - robot.fk(q - eye)) / (2 * step)


def settle_run(detector, target, rng, settle_error, noise_m=0.0002, noise_rad=0.0005,
               approach_ms=300, hold_ms=500, delay_ms=8):
    """
    Move to a target and hold near it: joints at 500 Hz, poses at 120 Hz stamped on arrival.

    Returns the first observation the detector gives and the joints the arm held.
    """
    start = ROBOT.lower / 2
    held = target + settle_error
    events = []
    for k in range(0, (approach_ms + hold_ms) * 1000 // 2000):
        t = k * 2 * MS
        w = min(t / (approach_ms * MS), 1.0)
        events.append((t, 0, (1 - w) * start + w * held))
    for k in range(0, (approach_ms + hold_ms) * 120 // 1000):
        capture = k * MS * 1000 // 120
        w = min(capture / (approach_ms * MS), 1.0)
        T = ROBOT.fk(((1 - w) * start + w * held)[None])[0]
        T[:3, 3] += rng.normal(0, noise_m, 3)
        T[:3, :3] = random_rotations(noise_rad, 1, rng)[0] @ T[:3, :3]
        events.append((capture + delay_ms * MS, 1, T))
    detector.start(target)
    for stamp, stream, item in sorted(events, key=lambda e: e[:2]):
        if stream == 0:
            detector.add_joint_state(stamp, item)
        else:
            detector.add_pose(stamp, item)
        observation = detector.observation()
        if observation is not None:
            return observation, held
    return None, held


def test_the_observation_averages_the_settled_poses_at_the_measured_joints():
    rng = np.random.default_rng(0)
    target = ROBOT.random_configurations(1, rng)[0]
    detector = SettleDetector(SettleConfig(tolerance=0.002, settle_time=0.3, settle_poses=5),
                              time_offset_ns=8 * MS)
    observation, held = settle_run(detector, target, rng, settle_error=0.0015)
    assert observation is not None
    assert observation.end_ns - observation.start_ns >= 300 * MS
    assert observation.poses >= 5 and observation.start_ns >= 300 * MS
    np.testing.assert_allclose(observation.q, held, atol=1e-12)
    # Averaging: the mean of ~36 poses is closer to the truth than the noise of one.
    mm, deg = pose_errors(observation.T[None], ROBOT.fk(held[None]))
    assert mm[0] < 0.2 * np.sqrt(3) / 2 and deg[0] < np.degrees(0.0005) * np.sqrt(3) / 2


def test_correction_to_the_node_removes_the_controller_residual():
    rng = np.random.default_rng(1)
    target = ROBOT.random_configurations(1, rng)[0]
    detector = SettleDetector(SettleConfig(tolerance=0.002), time_offset_ns=8 * MS)
    observation, held = settle_run(detector, target, rng, settle_error=0.0018, noise_m=0.0,
                                   noise_rad=0.0)
    truth = ROBOT.fk(target[None])
    uncorrected_mm, _ = pose_errors(observation.T[None], truth)
    # The nominal kinematics, a few mm off the arm's, is derivative enough.
    model = ROBOT.with_tool([0.003, 0.0, 0.002])
    corrected = correct_to_node(observation, target, numeric_derivative(model, observation.q))
    mm, deg = pose_errors(corrected[None], truth)
    assert uncorrected_mm[0] > 0.5 and mm[0] < uncorrected_mm[0] / 20 and deg[0] < 1e-3


def test_no_observation_while_moving_or_with_too_few_poses():
    rng = np.random.default_rng(2)
    target = ROBOT.random_configurations(1, rng)[0]
    detector = SettleDetector(SettleConfig(tolerance=0.002))
    observation, _ = settle_run(detector, target, rng, settle_error=0.003)   # never within
    assert observation is None and not detector.settled
    detector = SettleDetector(SettleConfig(settle_time=0.3, settle_poses=200))
    observation, _ = settle_run(detector, target, rng, settle_error=0.0)
    assert observation is None and detector.settled


def test_leaving_the_tolerance_restarts_the_window():
    detector = SettleDetector(SettleConfig(tolerance=0.01, settle_time=0.1, settle_poses=1))
    target = np.zeros(ROBOT.n)
    detector.start(target)
    for k in range(50):
        stamp = k * 5 * MS
        q = target + (0.02 if k == 20 else 0.0)          # one overshoot at 100 ms
        detector.add_joint_state(stamp, q)
        detector.add_pose(stamp, np.eye(4))
        assert (detector.observation() is None) == (stamp < 205 * MS)
    observation = detector.observation()
    assert observation.start_ns == 105 * MS and observation.joint_states == 29


def test_mean_pose_is_a_proper_rotation_average():
    rng = np.random.default_rng(3)
    base = ROBOT.fk(ROBOT.random_configurations(1, rng))[0]
    T = np.repeat(base[None], 400, axis=0)
    T[:, :3, :3] = random_rotations(0.05, 400, rng) @ base[:3, :3]
    mean = mean_pose(T)
    np.testing.assert_allclose(mean[:3, :3] @ mean[:3, :3].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(mean[:3, :3]) == pytest.approx(1.0)
    _, deg = pose_errors(mean[None], base[None])
    assert deg[0] < np.degrees(0.05) / 5


def test_a_tracker_holding_its_last_frame_is_stale_while_the_joints_move():
    tracker = StaleTracker(timeout=1.0, motion_tolerance=1e-3)
    frame = ROBOT.fk(np.zeros((1, ROBOT.n)))[0]
    q = np.zeros(ROBOT.n)
    stale = []
    for k in range(60):                                   # 0.5 s at 120 Hz
        now = k * 8 * MS
        q = q + 0.0005                                    # 0.06 rad/s: slow, adds up
        tracker.add_joint_state(now, q)
        stale.append(tracker.add_pose(now, frame))
    assert not stale[0] and all(stale[3:]) and tracker.condition(60 * 8 * MS).key == \
        'tracker_frozen'
    moved = frame.copy()
    moved[0, 3] += 1e-4
    assert not tracker.add_pose(61 * 8 * MS, moved) and tracker.condition(61 * 8 * MS) is None


def test_identical_poses_of_an_arm_at_rest_are_not_stale():
    tracker = StaleTracker()
    frame = np.eye(4)
    for k in range(50):
        tracker.add_joint_state(k * 8 * MS, np.zeros(3))
        assert not tracker.add_pose(k * 8 * MS, frame)
    assert tracker.condition(50 * 8 * MS) is None


def test_a_silent_tracker_is_named_while_joint_states_arrive():
    tracker = StaleTracker(timeout=1.0)
    for k in range(300):
        tracker.add_joint_state(k * 5 * MS, np.zeros(3))
    assert tracker.condition(1000 * MS) is None
    assert tracker.condition(1495 * MS).key == 'tracker_silent'
    tracker.add_pose(1495 * MS, np.eye(4))
    assert tracker.condition(1495 * MS) is None
    assert tracker.condition(5000 * MS) is None          # joints stopped too: nothing to say


@pytest.mark.parametrize('grid', [(3, 3), (4, 3, 5), (2, 4, 3, 2), (5,)])
def test_serpentine_order_steps_one_node_at_a_time(grid):
    psom = PSOM(np.full(len(grid), -1.0), np.full(len(grid), 2.0), list(grid))
    inputs = psom.training_inputs()
    rng = np.random.default_rng(4)
    shuffled = inputs[rng.permutation(len(inputs))]
    order = serpentine_order(shuffled)
    assert sorted(order.tolist()) == list(range(len(inputs)))
    levels = np.stack([np.searchsorted(np.unique(c), c) for c in shuffled[order].T], axis=1)
    steps = np.abs(np.diff(levels, axis=0))
    assert np.all(steps.sum(axis=1) == 1)                 # one axis, one level per move
    # The lexicographic order's longest move crosses the whole range; ours never does.
    longest = np.max(np.abs(np.diff(shuffled[order], axis=0)))
    assert longest < np.max(np.abs(np.diff(inputs, axis=0))) or len(grid) == 1


def test_serpentine_order_orders_any_inputs():
    inputs = np.random.default_rng(5).uniform(-1, 1, (50, 6))
    assert sorted(serpentine_order(inputs).tolist()) == list(range(50))
    with pytest.raises(ValueError):
        serpentine_order(np.zeros((0, 2)))
