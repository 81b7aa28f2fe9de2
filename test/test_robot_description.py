"""
robot_description on a live graph: sim_arm publishes it, learner and evaluator follow it.

1. sim_arm simulates a URDF chain with a finger branch, a camera and fixed joints exactly:
   its fk_answer and its end_effector_pose against Pinocchio, and it publishes the URDF.
2. A learner and an evaluator started before sim_arm wait for its description, take the
   joints from it, run the offline phase in a workspace narrower than the URDF limits
   (trig on the UR5: < 0.05 mm), and refuse a different description published later.
3. Every bad description, by parameter or on the topic, is one line and exit status 1.
"""

import threading
import time

from geometry_msgs.msg import PoseArray, PoseStamped
from kdecomp_ros import contract
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.graph.client import GraphClient
from kdecomp_ros.graph.processes import allocate_domain_id, ProcessGroup
from kdecomp_ros.ros import qos
from kdecomp_ros.ros.conversions import matrices_from_poses, stamp_from_ns, stamp_ns
from kdecomp_ros.ros.diagnostics import values_of as status_values
from kdecomp_ros.ros.fk_query import query_msg
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from urdf_helpers import ARM, pinocchio_fk, WORKSPACE

# About the description, not timing: an idealised arm that jumps to each target, with a pose
# of every joint state at its stamp (test_real_streams.py has the real set-up), and a learner
# that takes such jumps.
FAST_ARM = {'joint_state_rate_hz': 100.0, 'max_joint_velocity': 0.0, 'tracker_rate_hz': 0.0}
JUMPING = {'max_joint_speed': [1e4], 'settle_time': 0.05}
# A UR5 workspace inside its URDF limits (+-2 pi, the elbow +-pi), on every joint narrower.
UR5_LOWER = [-1.0, -2.0, -1.5, -1.5, -1.0, -1.0]
UR5_UPPER = [1.0, -0.5, 1.5, 0.5, 1.0, 1.0]


class Topic:
    """Keeps every message of one topic the client hears."""

    def __init__(self, node, msg_type, topic, profile):
        self.lock = threading.Lock()
        self.messages = []
        self.subscription = node.create_subscription(msg_type, topic, self._on, profile)

    def _on(self, msg):
        with self.lock:
            self.messages.append(msg)

    def wait(self, predicate, timeout=30.0):
        """Return the first message satisfying predicate; AssertionError after timeout."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                found = [m for m in self.messages if predicate(m)]
            if found:
                return found[0]
            time.sleep(0.05)
        raise AssertionError(f'no message as wanted within {timeout} s')


def mean_mm(status) -> float:
    """Return the mean_mm value of an evaluator status."""
    return float(status_values(status)['mean_mm'])


def wait_for_log(handle, text, timeout=60.0):
    """Wait until the node's log contains text."""
    deadline = time.monotonic() + timeout
    while text not in handle.log():
        assert time.monotonic() < deadline, f'{text!r} not in the log:\n{handle.log()}'
        time.sleep(0.1)


@pytest.fixture
def group(tmp_path):
    """Yield a process group and a client; every node still running must stop with 0."""
    group = ProcessGroup(allocate_domain_id(), tmp_path)
    client = GraphClient(group.domain_id)
    yield group, client
    client.close()
    statuses = group.stop_all()
    print(group.logs())
    assert all(code == 0 for code in statuses.values()), statuses
    assert 'Traceback' not in group.logs()


def test_sim_arm_simulates_a_urdf_chain_with_fingers_exactly(group, tmp_path):
    group, client = group
    path = tmp_path / 'arm.urdf'
    path.write_text(ARM)
    group.start('sim_arm', {'robot': str(path), 'tip_link': 'tcp', **FAST_ARM})
    node = client.node
    description = Topic(node, String, 'robot_description', qos.DESCRIPTION)
    assert description.wait(lambda m: True).data == ARM
    names = ['j1', 'j2', 'j3', 'j4', 'j5']
    rng = np.random.default_rng(4)
    q = rng.uniform(WORKSPACE[0], WORKSPACE[1], size=(40, 5))
    # The ground truth it answers (fk_query) ...
    answers = Topic(node, PoseArray, 'sim_arm/fk_answer', qos.QUERY)
    queries = node.create_publisher(JointTrajectory, 'sim_arm/fk_query', qos.QUERY)
    query = query_msg(names[::-1], q[:, ::-1], stamp_from_ns(77))    # mapped by name
    deadline = time.monotonic() + 30
    while not answers.messages:
        assert time.monotonic() < deadline, 'no fk_answer'
        queries.publish(query)
        time.sleep(0.5)
    T = matrices_from_poses(answers.wait(lambda m: stamp_ns(m.header.stamp) == 77).poses)
    expected = pinocchio_fk(ARM, 'world', 'tcp', names, q, rng)
    assert np.abs(T - expected).max() < 1e-9
    # ... and what it observes: each pose with the joint state of its stamp.
    joints = Topic(node, JointState, 'joint_states', qos.SAMPLE_SUBSCRIPTION)
    poses = Topic(node, PoseStamped, 'end_effector_pose', qos.SAMPLE_SUBSCRIPTION)
    target = q[0]
    client.command(names, target)
    state = joints.wait(lambda m: np.allclose(m.position, target, atol=1e-12))
    assert list(state.name) == names
    stamp = stamp_ns(state.header.stamp)
    pose = poses.wait(lambda m: stamp_ns(m.header.stamp) == stamp)
    observed = matrices_from_poses([pose.pose])
    assert np.abs(observed - pinocchio_fk(ARM, 'world', 'tcp', names, target[None],
                                          rng)).max() < 1e-9


def test_learner_takes_its_joints_from_robot_description_and_learns_a_narrow_workspace(group):
    group, client = group
    workspace = {'joint_lower': UR5_LOWER, 'joint_upper': UR5_UPPER}
    learner = group.start('learner', {'learner_type': 'trig', 'grid': [3], 'mode': 'frozen',
                                      **workspace, **JUMPING})
    evaluator = group.start('evaluator', {'period': 0.5, 'test_size': 500, **workspace})
    for handle in (learner, evaluator):        # no robot yet: they wait, and say so
        wait_for_log(handle, 'waiting for the robot description on /robot_description')
    commands = Topic(client.node, JointState, 'joint_command', qos.COMMAND)
    group.start('sim_arm', {'robot': 'ur5_urdf', **FAST_ARM})
    for handle in (learner, evaluator):
        wait_for_log(handle, 'robot ur5_urdf from /robot_description: chain base_link -> tool0')
    answer = client.call(Trigger, '/learner/start_offline_phase', timeout=180)
    assert answer.success, answer.message
    assert 'total 54' in answer.message              # trig, grid 3, chains of 3 + 3 joints
    # Every target of the offline phase lay in the workspace, none at the URDF limits.
    with commands.lock:
        targets = np.array([m.position for m in commands.messages])
        assert all(list(m.name) == load_robot('ur5_urdf').joint_names
                   for m in commands.messages)
    assert len(targets) >= 54
    assert np.all(targets >= np.array(UR5_LOWER) - 1e-12)
    assert np.all(targets <= np.array(UR5_UPPER) + 1e-12)
    # (The round in flight at the swap may still carry the untrained model's answer.)
    status = client.wait_for_status(contract.TEST_SET_STATUS, lambda s: s.level != s.STALE
                                    and mean_mm(s) < 0.05, timeout=20)
    print('ur5 trig in the workspace:', status_values(status), answer.message)
    assert int(status_values(status)['n_test']) == 500
    # Another robot on the topic: refused with a WARN, the running calibration goes on.
    other = client.node.create_publisher(String, 'robot_description', qos.DESCRIPTION)
    other.publish(String(data=load_robot('panda').description))
    for handle in (learner, evaluator):
        wait_for_log(handle, 'a different robot description, refused')
        assert handle.alive()
    status = client.wait_for_status(contract.TEST_SET_STATUS, lambda s: s.level != s.STALE,
                                    timeout=20)
    assert mean_mm(status) < 0.05


def _replace(old, new, text=ARM):
    assert old in text
    return text.replace(old, new)


UR5 = load_robot('ur5_urdf').description
XACRO = '<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:arm/></robot>'
FLOATING = _replace('name="j2" type="revolute"', 'name="j2" type="floating"')
PLANAR = _replace('name="j3" type="prismatic"', 'name="j3" type="planar"')
ARM_WORKSPACE = {'tip_link': 'tcp', 'joint_lower': WORKSPACE[0], 'joint_upper': WORKSPACE[1]}
BAD = [
    ('learner', {'robot_description': ARM[:-20]}, 'robot_description: not a valid URDF'),
    ('learner', {'robot_description': XACRO}, 'a xacro file, not a URDF: expand it first'),
    ('learner', {'robot_description': FLOATING, 'tip_link': 'tcp'}, 'joint j2 is floating'),
    ('learner', {'robot_description': PLANAR, 'tip_link': 'tcp'}, 'joint j3 is planar'),
    ('learner', {'robot_description': ARM, 'learner_type': 'trig', **ARM_WORKSPACE},
     'learner trig learns revolute joints only, and j3 is prismatic'),
    ('learner', {'robot_description': UR5, 'learner_type': 'dh'},
     "learner_type: 'dh' is not one of psom, gmm, trig"),
    ('learner', {'robot_description': ARM, 'tip_link': 'thumb'},
     "tip_link 'thumb' is not a link"),
    ('learner', {'robot_description': ARM},
     'several tip links below world: finger_l, finger_r; choose one with tip_link'),
    ('learner', {'robot_description': ARM, 'tip_link': 'tcp'},
     'continuous joint(s) j4 have no limits: give a calibration workspace'),
    ('learner', {'robot_description': UR5, 'joint_lower': UR5_LOWER,
                 'joint_upper': UR5_UPPER[:2] + [4.0] + UR5_UPPER[3:]},
     'workspace of joint elbow_joint: [-1.5, 4.0] is outside the URDF limits'),
    ('evaluator', {'robot_description': UR5, 'joint_lower': UR5_LOWER,
                   'joint_upper': UR5_UPPER[:2] + [4.0] + UR5_UPPER[3:]},
     'workspace of joint elbow_joint: [-1.5, 4.0] is outside the URDF limits'),
    ('evaluator', {'robot_description': FLOATING, 'tip_link': 'tcp'}, 'joint j2 is floating'),
    ('sim_arm', {'robot': 'ur5', 'tip_link': 'tool0'}, 'apply to URDF robots only'),
]


def test_each_bad_description_is_one_line_and_exit_1(group, tmp_path):
    group, client = group
    xacro = tmp_path / 'arm.urdf.xacro'
    xacro.write_text(XACRO)
    floating = tmp_path / 'floating.urdf'
    floating.write_text(FLOATING)
    cases = BAD + [('sim_arm', {'robot': str(xacro)}, 'expand it first'),
                   ('sim_arm', {'robot': str(floating), 'tip_link': 'tcp'},
                    'joint j2 is floating')]
    handles = [(group.start(node, params, name=f'{node}_{k}'), why)
               for k, (node, params, why) in enumerate(cases)]
    # No parameter: the learner waits for the topic, and a bad description there ends it too.
    waiting = group.start('learner', {}, name='learner_on_topic')
    wait_for_log(waiting, 'waiting for the robot description')
    bad = client.node.create_publisher(String, 'robot_description', qos.DESCRIPTION)
    bad.publish(String(data=ARM[:-20]))
    handles.append((waiting, 'cannot start: /robot_description: not a valid URDF'))
    for handle, why in handles:
        assert handle.popen.wait(90) == 1, handle.log()
        log = handle.log()
        lines = [line for line in log.splitlines() if 'cannot start' in line]
        assert len(lines) == 1 and why in lines[0], log
        assert 'Traceback' not in log, log
        group.nodes.remove(handle)          # its exit status 1 is the point
