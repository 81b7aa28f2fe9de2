"""The offline phase over streams: settled observations, retry, failure naming the target."""

import threading

from kdecomp_ros.calibration.offline_phase import ArmTimeout, CommandedArm
from kdecomp_ros.calibration.settling import SettleConfig
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.metrics import summarize
from kdecomp_ros.core.recipes import recipe_rng, train_offline
from kdecomp_ros.core.robot import load_robot
import numpy as np
import pytest

MS = 1_000_000                                  # ns
SETTLE = SettleConfig(tolerance=1e-3, settle_time=0.05, settle_poses=3, latency_guard=0.0)


class Streams:
    """A driver and a tracker: joint states and poses every 5 ms, from the command's thread."""

    def __init__(self, arm: CommandedArm, pose=lambda q: np.eye(4)):
        self.arm, self.pose, self.stamp = arm, pose, 0

    def report(self, q: np.ndarray, steps: int, poses: bool = True) -> None:
        for _ in range(steps):
            self.stamp += 5 * MS
            self.arm.add_joint_state(self.stamp, q)
            if poses:
                self.arm.add_pose(self.stamp, self.pose(q))


def test_an_observation_is_the_mean_of_the_settled_window():
    commands = []
    arm = CommandedArm(commands.append, SETTLE, settle_timeout=5.0)
    streams = Streams(arm, lambda q: np.eye(4))
    shift = iter([0.0, 0.2])

    def command(target):
        commands.append(target)
        streams.report(target + 0.5, 5)                  # not there yet: not averaged
        offset = next(shift, 0.0)
        streams.pose = lambda q: _translation(offset)
        streams.report(target, 15)

    arm._command = command
    poses = arm.observe(np.array([[0.1, 0.2], [0.3, 0.4]]))
    assert arm.samples == 2 and poses.shape == (2, 4, 4)
    np.testing.assert_allclose(poses[1][:3, 3], [0.2, 0.0, 0.0])
    assert len(arm.target_times) == 2 and 's per target' in arm.report()


def _translation(x: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = x
    return T


def test_a_residual_is_corrected_with_a_model_or_reported_without_one():
    target = np.array([0.0, 0.0])
    residual = np.array([5e-4, 0.0])

    def derivative(q):
        d = np.zeros((2, 4, 4))
        d[0, 0, 3] = 1.0                                 # x = q1 (m per rad)
        return d

    for model, expect_x, uncorrected in [(derivative, 0.0, 0), (None, 5e-4, 1)]:
        arm = CommandedArm(lambda q: None, SETTLE, 5.0, derivative=model)
        streams = Streams(arm, lambda q: _translation(q[0]))
        arm._command = lambda q: streams.report(q + residual, 20)
        pose = arm.observe(target[None])[0]
        assert pose[0, 3] == pytest.approx(expect_x, abs=1e-12)
        assert arm.uncorrected == uncorrected
    assert 'without a first-order correction' in arm.report()


def test_a_target_is_retried_once_then_the_phase_fails_naming_it():
    attempts = []
    arm = CommandedArm(lambda q: None, SETTLE, settle_timeout=0.1, resend_period=10.0)
    streams = Streams(arm)

    def occluded_once(q):
        attempts.append(q)
        streams.report(q, 20, poses=len(attempts) > 1)   # the first attempt sees no pose

    arm._command = occluded_once
    arm.observe(np.zeros((1, 2)))
    assert len(attempts) == 2 and arm.samples == 1

    arm = CommandedArm(lambda q: None, SETTLE, settle_timeout=0.1, resend_period=10.0)
    streams = Streams(arm)
    arm._command = lambda q: streams.report(q, 20, poses=False)
    with pytest.raises(ArmTimeout, match=r'configuration \[0.5, 0.25\] in 2 attempts.*no '
                       'end_effector_pose'):
        arm.observe(np.array([[0.5, 0.25]]))


@pytest.mark.parametrize('report, match', [
    (lambda streams, q: None, 'no joint_states arrived'),
    (lambda streams, q: streams.report(q + 1.0, 5), 'did not settle'),
    (lambda streams, q: streams.report(q, 2), 'did not settle')])
def test_timeouts_say_why(report, match):
    arm = CommandedArm(lambda q: None, SETTLE, settle_timeout=0.1, resend_period=0.02)
    streams = Streams(arm)
    arm._command = lambda q: report(streams, q)
    with pytest.raises(ArmTimeout, match=match):
        arm.observe(np.zeros((1, 2)))


def test_streams_from_another_thread():
    """The node's plumbing: the phase waits in a worker, the streams arrive on the caller's."""
    targets = []
    arm = CommandedArm(targets.append, SETTLE, settle_timeout=5.0)
    streams = Streams(arm)
    result = {}
    worker = threading.Thread(target=lambda: result.update(T=arm.observe(np.eye(2) * 0.1)))
    worker.start()
    while worker.is_alive():
        if targets:
            streams.report(targets[-1], 1)
        worker.join(0.001)
    assert result['T'].shape == (2, 4, 4)


class _Unmeasured:
    """The same arm with only `observe`: the recipe cannot see the measured joints."""

    def __init__(self, arm):
        self.observe = arm.observe


@pytest.mark.parametrize('measured', [True, False])
def test_trig_learns_at_the_measured_joints_a_controller_misses_the_nodes_by(measured):
    robot = load_robot('paper5')
    rng = np.random.default_rng(7)
    arm = CommandedArm(lambda q: None, SETTLE, 5.0)
    streams = Streams(arm, lambda q: robot.fk(q[None])[0])
    # Each target is missed by up to 0.8 mrad (inside the settle tolerance), as a real
    # controller's residual; no model yet, so nothing corrects it to the node.
    arm._command = lambda q: streams.report(q + rng.uniform(-8e-4, 8e-4, q.shape), 20)
    decomp = make_decomposition('trig', robot.joint_names, robot.lower, robot.upper, 3)
    train_offline(decomp, arm if measured else _Unmeasured(arm), recipe_rng(0))
    q = robot.random_configurations(300, np.random.default_rng(1))
    error = summarize(decomp.predict(q), robot.fk(q))['mean_mm']
    if measured:
        assert error < 1e-3, error              # exact data: the model is exact
        assert 'raw observations at their measured joints' in arm.report()
    else:
        assert error > 0.05, error              # the residuals, attributed to the nodes
