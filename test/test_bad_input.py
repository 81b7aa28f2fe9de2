"""
Bad input on a live graph: counted, logged, never learned from, never a crash.

sim_arm runs only as the ground-truth oracle (its own streams are remapped away), so the
test is the only publisher of `joint_states` / `end_effector_pose` and knows exactly what
the learner saw.  The learner starts from a model file trained here with the core, in
mode concurrent: anything it learned from would change the evaluator's test-set error.
"""

import threading
import time

from geometry_msgs.msg import PoseStamped
from kdecomp_ros import contract
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.model_io import load_model, save_model
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.graph.client import GraphClient
from kdecomp_ros.graph.processes import allocate_domain_id, ProcessGroup
from kdecomp_ros.ros import qos
from kdecomp_ros.ros.conversions import matrix_from_pose_msg, pose_msgs_from_matrices
from kdecomp_ros.ros.conversions import stamp_from_ns, stamp_ns
from kdecomp_ros.ros.diagnostics import values_of as status_values
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState


ROBOT = load_robot('paper5')


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    """sim_arm (oracle only), learner from a trained model, evaluator, and a client."""
    tmp = tmp_path_factory.mktemp('bad_input')
    decomp = make_decomposition('psom', ROBOT.joint_names, ROBOT.lower, ROBOT.upper, 5)
    fit_offline(decomp, SimulatedArm(ROBOT))
    save_model(tmp / 'model.npz', decomp)
    group = ProcessGroup(allocate_domain_id(), tmp)
    group.start('sim_arm', {'joint_state_rate_hz': 20.0},
                remap={'joint_states': 'sim/joint_states',
                       'end_effector_pose': 'sim/end_effector_pose'})
    # About bad input, not timing: a 1 ns max_joint_state_gap pairs a pose only with a
    # joint state of its own stamp, so a pose sent with a refused joint state is not learned
    # between its neighbours (test_real_streams.py pairs real streams); the stamps are exact,
    # so the offset is given (0), not estimated, and no pair waits for an estimate.
    group.start('learner', {'model_path': str(tmp / 'model.npz'),
                            'diagnostics_period': 0.5, 'max_joint_state_gap': 1e-9,
                            'estimate_time_offset': False})
    group.start('evaluator', {'period': 0.5})
    client = GraphClient(group.domain_id)
    yield group, client, load_model(tmp / 'model.npz')
    client.close()
    statuses = group.stop_all()
    print(group.logs())
    assert all(code == 0 for code in statuses.values()), statuses


class Publisher:
    """Publishes joint states and poses with stamps it chooses."""

    def __init__(self, client):
        node = client.node
        self.clock = node.get_clock()
        self.joints = node.create_publisher(JointState, 'joint_states', qos.SAMPLES)
        self.poses = node.create_publisher(PoseStamped, 'end_effector_pose', qos.SAMPLES)
        self.predicted = {}
        self.lock = threading.Lock()
        node.create_subscription(PoseStamped, 'learner/predicted_pose', self._on_predicted,
                                 qos.SAMPLES)
        self.last = self.clock.now().nanoseconds

    def _on_predicted(self, msg):
        with self.lock:
            self.predicted[stamp_ns(msg.header.stamp)] = matrix_from_pose_msg(msg.pose)

    def wait_matched(self, timeout: float = 30.0) -> None:
        """Wait until the learner (and the evaluator, for poses) subscribe to our topics."""
        deadline = time.monotonic() + timeout
        while (self.joints.get_subscription_count() < 1
               or self.poses.get_subscription_count() < 2):
            assert time.monotonic() < deadline, 'the learner never subscribed to our topics'
            time.sleep(0.1)
        time.sleep(0.5)

    def stamp(self) -> int:
        """Return a fresh stamp, later than any used before."""
        self.last = max(self.clock.now().nanoseconds, self.last + 1_000_000)
        return self.last

    def joint_state(self, stamp, names, positions):
        msg = JointState(name=list(names), position=[float(v) for v in positions])
        msg.header.stamp = stamp_from_ns(stamp)
        self.joints.publish(msg)

    def joint_state_bytes(self, stamp, names, positions, keep):
        """Publish the CDR bytes of a joint state cut to its first `keep` bytes."""
        msg = JointState(name=list(names), position=[float(v) for v in positions])
        msg.header.stamp = stamp_from_ns(stamp)
        self.joints.publish(serialize_message(msg)[:keep])

    def pose(self, stamp, T, frame='base', quat=None, position=None):
        msg = PoseStamped(pose=pose_msgs_from_matrices(T)[0])
        msg.header.stamp = stamp_from_ns(stamp)
        msg.header.frame_id = frame
        if quat is not None:
            o = msg.pose.orientation
            o.x, o.y, o.z, o.w = quat
        if position is not None:
            p = msg.pose.position
            p.x, p.y, p.z = position
        self.poses.publish(msg)


def wait_values(client, name, predicate, timeout=15.0):
    """Return the values of the first fresh status `name` whose values satisfy predicate."""
    return status_values(client.wait_for_status(
        name, lambda s: s.level != s.STALE and predicate(status_values(s)), timeout=timeout))


def test_bad_input_is_counted_and_never_learned(graph):
    group, client, model = graph
    pub = Publisher(client)
    client.wait_for_status(contract.TEST_SET_STATUS, lambda s: s.level != s.STALE, timeout=40)
    pub.wait_matched()         # messages sent before discovery would be lost, not rejected
    names = ROBOT.joint_names
    rng = np.random.default_rng(11)

    # A good pair with the joints in reverse order: mapped by name, predicted, learned.
    q = ROBOT.random_configurations(1, rng)[0]
    stamp = pub.stamp()
    pub.joint_state(stamp, names[::-1], q[::-1])
    pub.pose(stamp, ROBOT.fk(q))
    learner = wait_values(client, contract.LEARNER_STATUS,
                          lambda v: v[contract.KEY_SAMPLES_LEARNED] == '1')
    deadline = time.monotonic() + 5
    while stamp not in pub.predicted and time.monotonic() < deadline:
        time.sleep(0.05)
    np.testing.assert_allclose(pub.predicted[stamp], model.predict(q[None])[0], atol=1e-9)
    wrong = ROBOT.fk(q)
    wrong[:3, 3] += 1.0
    pub.joint_state(stamp, names, q)                     # duplicated stamps
    pub.pose(stamp, wrong)
    time.sleep(1.0)
    before = wait_values(client, contract.TEST_SET_STATUS, lambda v: True)

    # The flood.  Every bad joint state comes with a pose that would be harmful to learn.
    bad_joints = [
        (names, [np.nan] + list(q[1:])),                 # NaN
        (names, [np.inf] + list(q[1:])),                 # inf
        (names, q[:-1]),                                 # wrong length
        (names[:-1] + ['elbow'], q),                     # a stranger instead of one
        (names[:-1] + [names[0]], q),                    # duplicate name
        (names[:-1], q[:-1]),                            # a joint missing
    ]
    bad_poses = [
        {'quat': (0.0, 0.0, 0.0, 0.0)},                  # zero quaternion
        {'quat': (0.0, 0.0, 0.0, 2.0)},                  # non-unit quaternion
        {'position': (np.nan, 0.0, 0.0)},                # NaN position
        {'frame': 'world'},                              # wrong frame_id
    ]
    for _ in range(3):
        for bad_names, values in bad_joints:
            stamp = pub.stamp()
            pub.joint_state(stamp, bad_names, values)
            pub.pose(stamp, wrong)                       # left without a joint state
        for kwargs in bad_poses:
            stamp = pub.stamp()
            pub.joint_state(stamp, names, q)             # left without a pose
            pub.pose(stamp, wrong, **kwargs)
        stamp = pub.stamp()
        pub.joint_state_bytes(stamp, names, q, 60)       # bytes cut short (in the names)
        pub.pose(stamp, wrong)
    old = pub.stamp() - 500_000_000                      # out of order
    pub.joint_state(old, names, q)
    pub.pose(old, wrong)
    future = pub.stamp() + 3600 * 10 ** 9                # far in the future
    pub.joint_state(future, names, q)
    pub.pose(future, wrong)
    pub.pose(pub.stamp(), wrong)                         # a pose with no joint state at all
    # Two streams arrive in no fixed order; once all is in, a lone joint state and a lone
    # pose later than everything make every unpaired message count (the last pose waits).
    time.sleep(0.5)
    pub.joint_state(pub.stamp(), names, q)
    time.sleep(0.2)
    pub.pose(pub.stamp(), wrong)

    expected = {'non_finite': 9, 'length_mismatch': 3, 'unknown_names': 0,
                'duplicate_names': 3, 'missing_names': 6, 'non_unit_quaternion': 6,
                'wrong_frame': 3, 'stamp_out_of_order': 2, 'duplicate_stamp': 2,
                'future_stamp': 2, 'malformed': 3}
    # Poses without a joint state of their stamp are dropped, not refused: the 21 sent with
    # a bad joint state, the lone one, and the last one (after pair_timeout).  Joint states
    # without a pose are normal traffic.
    dropped = 21 + 1 + 1

    def counted(values):
        return (all(int(values.get(contract.rejected_key(k), 0)) == n
                    for k, n in expected.items())
                and int(values[contract.KEY_POSES_DROPPED]) == dropped)

    learner = wait_values(client, contract.LEARNER_STATUS, counted)
    assert learner[contract.KEY_SAMPLES_LEARNED] == '1', learner
    after = wait_values(client, contract.TEST_SET_STATUS, lambda v: True)
    assert (after['mean_mm'], after['max_mm']) == (before['mean_mm'], before['max_mm'])
    evaluator_online = wait_values(client, contract.ONLINE_STATUS, lambda v: True)
    assert int(evaluator_online['rejected']) >= 9     # the bad poses, seen by it too
    assert all(h.alive() for h in group.nodes), group.logs()
    assert 'ignored' in next(h for h in group.nodes if h.name == 'learner').log()


def test_bad_joint_commands_do_not_move_the_arm(graph):
    group, client, _ = graph
    states = []
    client.node.create_subscription(JointState, 'sim/joint_states',
                                    lambda m: states.append(list(m.position)), qos.SAMPLES)
    command = client.node.create_publisher(JointState, 'joint_command', qos.COMMAND)
    time.sleep(1.0)
    for names, values in [(ROBOT.joint_names, [np.nan, 0, 0, 0, 0]),
                          (ROBOT.joint_names[::-1][:4] + ['x'], [0.1] * 5),
                          (ROBOT.joint_names, [3.0] * 5),              # outside the ranges
                          (ROBOT.joint_names, [0.1] * 4)]:
        command.publish(JointState(name=list(names), position=[float(v) for v in values]))
    time.sleep(1.0)
    assert states and all(np.allclose(s, 0.0) for s in states)
    assert all(h.alive() for h in group.nodes), group.logs()
    assert 'ignored joint_command' in next(h for h in group.nodes if h.name == 'sim_arm').log()
