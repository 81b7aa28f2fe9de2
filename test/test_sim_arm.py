"""sim_arm as a real set-up: a driver and a tracker on their own rates, late, lossy."""

import threading
import time

from geometry_msgs.msg import PoseStamped
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.graph.client import GraphClient
from kdecomp_ros.graph.processes import allocate_domain_id, ProcessGroup
from kdecomp_ros.nodes.sim_arm import DelayedTracker
from kdecomp_ros.ros import qos
from kdecomp_ros.ros.conversions import matrices_from_poses, stamp_ns
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

ROBOT = load_robot('paper5')
MS = 1_000_000


def test_delayed_tracker_timing():
    rng = np.random.default_rng(0)
    tracker = DelayedTracker(100.0, 0.008, stamp_at_capture=False, dropout=0.25, rng=rng)
    frames, captured = [], []

    def observe():
        captured.append(now)
        return now

    for k in range(5000):                                 # 5 s of 1 kHz ticks
        now = k * MS
        frames += tracker.tick(now, observe)
    # Every frame is a capture delivered 8 ms later, stamped on arrival; a quarter lost.
    assert all(stamp == pose + 8 * MS for stamp, pose in frames)
    assert len(captured) == 500 and 0.65 < len(frames) / len(captured) < 0.85
    at_capture = DelayedTracker(100.0, 0.008, True, 0.0, rng)
    frames = [f for k in range(100) for f in at_capture.tick(k * MS, lambda: k * MS)]
    # Stamped at capture: the stamp is the capture time, even though delivered 8 ms later.
    expected = [k * 10 * MS for k in range(10)]
    assert [stamp for stamp, _ in frames] == [pose for _, pose in frames] == expected


@pytest.fixture(scope='module')
def arm(tmp_path_factory):
    """Run sim_arm at 200 Hz joints / 60 Hz tracker, 8 ms late, stamped on arrival."""
    group = ProcessGroup(allocate_domain_id(), tmp_path_factory.mktemp('sim_arm'))
    group.start('sim_arm', {
        'joint_state_rate_hz': 200.0, 'tracker_rate_hz': 60.0, 'tracker_delay': 0.008,
        'tracker_stamp': 'receive', 'tracker_dropout': 0.2, 'extra_joints': ['finger'],
        'max_joint_velocity': 1.0})
    client = GraphClient(group.domain_id)
    yield client
    client.close()
    statuses = group.stop_all()
    print(group.logs())
    assert all(code == 0 for code in statuses.values()), statuses


class Recorder:
    """Keeps every joint state and pose sim_arm publishes."""

    def __init__(self, node):
        self.lock = threading.Lock()
        self.joints, self.poses = [], []
        node.create_subscription(JointState, 'joint_states', self._on_joints,
                                 qos.SAMPLE_SUBSCRIPTION)
        node.create_subscription(PoseStamped, 'end_effector_pose', self._on_pose,
                                 qos.SAMPLE_SUBSCRIPTION)

    def _on_joints(self, msg):
        with self.lock:
            self.joints.append((stamp_ns(msg.header.stamp), list(msg.name),
                                np.array(msg.position)))

    def _on_pose(self, msg):
        with self.lock:
            self.poses.append((stamp_ns(msg.header.stamp), matrices_from_poses([msg.pose])[0]))

    def wait(self, predicate, timeout=20.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if predicate(self):
                    return True
            time.sleep(0.05)
        return False


def test_joint_states_carry_the_extra_joints_and_poses_are_late_and_stamped_on_arrival(arm):
    recorder = Recorder(arm.node)
    assert recorder.wait(lambda r: len(r.poses) >= 60), 'no tracker frames'
    with recorder.lock:
        joints, poses = list(recorder.joints), list(recorder.poses)
    assert all(names == ROBOT.joint_names + ['finger'] and q[-1] == 0.0
               for _, names, q in joints)
    by_stamp = {stamp: q[:-1] for stamp, _, q in joints}
    matched = 0
    for stamp, T in poses:
        q = by_stamp.get(stamp - 8 * MS)           # captured with that joint state
        if q is not None:
            matched += 1
            np.testing.assert_allclose(T, ROBOT.fk(q[None])[0], atol=1e-9)
    # Frames captured before we subscribed have no joint state here; the rest all match.
    assert matched >= len(poses) - 3
    assert not any(stamp in by_stamp for stamp, _ in poses)


def test_a_one_point_joint_trajectory_moves_the_arm(arm):
    recorder = Recorder(arm.node)
    publisher = arm.node.create_publisher(JointTrajectory, 'joint_trajectory', qos.COMMAND)
    target = (ROBOT.lower + ROBOT.upper) / 2 + 0.2
    msg = JointTrajectory(joint_names=ROBOT.joint_names[::-1])
    msg.points = [JointTrajectoryPoint(positions=target[::-1].tolist())]

    def arrived(r):
        return bool(r.joints) and np.allclose(r.joints[-1][2][:-1], target, atol=1e-9)

    deadline = time.monotonic() + 20
    while not recorder.wait(arrived, timeout=1.0) and time.monotonic() < deadline:
        publisher.publish(msg)                     # until the subscription is matched
    assert recorder.wait(arrived, timeout=1.0)
