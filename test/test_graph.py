"""
Integration tests on a live graph: sim_arm, learner and evaluator as separate processes.

One module-scoped graph (paper5, 2 chains, grid 5, noise off; sim_arm at 100 Hz moving at
once to speed up the offline phase) runs the scenarios of issue 3 in order:
1. the offline phase (Algorithms 1-2 over ROS) brings the test-set mean below 0.5 mm;
2. after ~/save_model, a learner killed and restarted with model_path shows the same error;
3. tool_offset [0.4, 0, 0] set on sim_arm at run time: the error jumps, then with mode
   n2_only falls below 10 mm within 1000 online samples.
A separate short graph checks startup failures (bad parameter, bad model file) and the
test set read from a recorded MCAP bag.
"""

import time

from geometry_msgs.msg import PoseStamped
from kdecomp_ros import contract
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.metrics import summarize
from kdecomp_ros.core.model_io import save_model
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.graph.client import GraphClient
from kdecomp_ros.graph.processes import allocate_domain_id, ProcessGroup
from kdecomp_ros.ros import qos
from kdecomp_ros.ros.conversions import pose_msgs_from_matrices, stamp_from_ns, stamp_ns
from kdecomp_ros.ros.diagnostics import values_of as status_values
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger


SIM = 'sim_arm'
LEARNER = 'learner'
EVALUATOR = 'evaluator'
# These tests are about learning, not timing: an idealised arm that jumps to each target,
# with a pose of every joint state at its stamp (test_real_streams.py has the real set-up),
# and a learner that takes such jumps.
FAST_ARM = {'joint_state_rate_hz': 100.0, 'max_joint_velocity': 0.0, 'tracker_rate_hz': 0.0}
# (and a short settle_time: the idealised arm is exactly at each target at once; its
# stamps are exact, so the offset is given, 0, and no pair waits for an estimate)
JUMPING = {'max_joint_speed': [1e4], 'settle_time': 0.05, 'estimate_time_offset': False}
# For a learner or evaluator without sim_arm: what sim_arm would publish on robot_description.
PAPER5 = {'robot_description': load_robot('paper5').description}


def mean_mm(status) -> float:
    """Return the mean_mm value of an evaluator status."""
    return float(status_values(status)['mean_mm'])


def learned(client) -> int:
    """Return samples_learned of a fresh learner status."""
    status = client.wait_for_status(contract.LEARNER_STATUS, timeout=10)
    return int(status_values(status)[contract.KEY_SAMPLES_LEARNED])


def run_offline_phase(client):
    """Start the learner's offline phase; check a second call is refused; return the answer."""
    first = client.call_async(Trigger, '/learner/start_offline_phase')
    time.sleep(0.3)
    second = client.call(Trigger, '/learner/start_offline_phase', timeout=5)
    assert not second.success and 'already running' in second.message
    answer = client.wait_future(first, 120, 'start_offline_phase')
    assert answer.success, answer.message
    return answer


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    """Start the three nodes and a client; a clean SIGINT stop (exit 0) of each is checked."""
    tmp = tmp_path_factory.mktemp('graph')
    group = ProcessGroup(allocate_domain_id(), tmp)
    model_path = str(tmp / 'model.npz')
    group.start(SIM, FAST_ARM)
    learner = group.start(LEARNER, {'model_path': model_path, **JUMPING})
    group.start(EVALUATOR, {'period': 0.5})
    client = GraphClient(group.domain_id)
    state = {'group': group, 'client': client, 'learner': learner, 'model_path': model_path}
    yield state
    client.close()
    statuses = group.stop_all()
    print(group.logs())      # pytest shows it only when something failed
    assert all(code == 0 for code in statuses.values()), statuses


def test_untrained_learner_answers_with_large_error(graph):
    client = graph['client']
    status = client.wait_for_status(contract.TEST_SET_STATUS, lambda s: s.level != s.STALE,
                                    timeout=40)
    assert status.level == status.ERROR
    assert mean_mm(status) > 100.0
    learner = status_values(client.wait_for_status(contract.LEARNER_STATUS, timeout=10))
    assert learner[contract.KEY_PHASE] == contract.PHASE_IDLE


def test_offline_phase_reaches_half_a_millimetre(graph):
    client = graph['client']
    answer = run_offline_phase(client)
    # paper5 in 3 + 2 joints, grid 5: 125 + 25 poses; the reference is a grid node.
    assert 'samples per chain [125, 25]' in answer.message and 'total 150' in answer.message
    # The round in flight at the swap may still carry the untrained model's answer: the next
    # round is asked after the swap.
    client.wait_for_status(contract.TEST_SET_STATUS, lambda s: s.level != s.STALE, timeout=10)
    status = client.wait_for_status(contract.TEST_SET_STATUS,
                                    lambda s: s.level != s.STALE, timeout=10)
    print('after offline phase:', status_values(status), answer.message)
    assert mean_mm(status) < 0.5
    assert status.level == status.OK
    values = status_values(status)
    assert int(values['n_test']) == 1000
    assert {'mean_mm', 'std_mm', 'q95_mm', 'max_mm', 'mean_deg', 'q95_deg'} <= set(values)


def test_restarted_learner_with_saved_model_has_the_same_error(graph):
    client, group = graph['client'], graph['group']
    results = client.set_parameters('/learner', {'mode': 'frozen'})
    assert results[0].successful, results[0].reason
    saved = client.call(Trigger, '/learner/save_model')
    assert saved.success, saved.message
    before = mean_mm(client.wait_for_status(contract.TEST_SET_STATUS,
                                            lambda s: s.level != s.STALE, timeout=10))
    # Kill the learner (SIGKILL: nothing is written at exit), restart from the model file.
    graph['learner'].kill()
    graph['learner'].popen.wait(10)
    group.nodes.remove(graph['learner'])
    stale = client.wait_for_status(contract.TEST_SET_STATUS, lambda s: s.level == s.STALE,
                                   timeout=10)
    assert 'learner/fk_query' in stale.message
    graph['learner'] = group.start(LEARNER, {'model_path': graph['model_path'],
                                             'mode': 'frozen', **JUMPING})
    status = client.wait_for_status(contract.TEST_SET_STATUS, lambda s: s.level != s.STALE,
                                    timeout=40)
    print('before restart', before, 'after', mean_mm(status))
    assert abs(mean_mm(status) - before) < 1e-6
    learner = status_values(client.wait_for_status(contract.LEARNER_STATUS, timeout=10))
    assert learner[contract.KEY_PHASE] == contract.PHASE_ONLINE
    assert learner[contract.KEY_MODE] == 'frozen'


def test_ik_goals_are_answered_from_the_learned_model(graph):
    client, robot = graph['client'], load_robot('paper5')
    node = client.node
    answers = {}
    node.create_subscription(JointState, 'learner/ik_solution',
                             lambda m: answers.__setitem__(stamp_ns(m.header.stamp), m),
                             qos.QUERY)
    goals = node.create_publisher(PoseStamped, 'learner/ik_goal', qos.QUERY)
    deadline = time.monotonic() + 20
    while goals.get_subscription_count() == 0:
        assert time.monotonic() < deadline, 'learner never subscribed to ~/ik_goal'
        time.sleep(0.1)
    q_goal = robot.random_configurations(5, np.random.default_rng(9))
    targets = robot.fk(q_goal)
    targets = np.concatenate([targets, targets[:1]])
    targets[-1, :3, 3] = [10.0, 0.0, 0.0]               # far out of reach
    for i, T in enumerate(targets):
        msg = PoseStamped(pose=pose_msgs_from_matrices(T[None])[0])
        msg.header.stamp = stamp_from_ns(1_000 + i)
        msg.header.frame_id = 'base'
        goals.publish(msg)
    deadline = time.monotonic() + 20
    while len(answers) < len(targets):
        assert time.monotonic() < deadline, f'{len(answers)} of {len(targets)} IK answers'
        time.sleep(0.05)
    q = np.array([answers[1_000 + i].position for i in range(len(targets))])
    assert np.all(q >= robot.lower - 1e-12) and np.all(q <= robot.upper + 1e-12)
    # The true error of the solutions: the learned model is accurate to ~0.1 mm.
    true_error_mm = np.linalg.norm(robot.fk(q[:-1])[:, :3, 3] - targets[:-1, :3, 3], axis=1)
    assert true_error_mm.max() < 2.0, true_error_mm
    assert answers[1_005].name == robot.joint_names


def test_tool_offset_is_learned_by_n2_only_within_1000_samples(graph):
    client = graph['client']
    rng = np.random.default_rng(5)
    robot = load_robot('paper5')
    command = client.node.create_publisher(JointState, 'joint_command', qos.COMMAND)

    def wander():
        q = robot.random_configurations(1, rng)[0]
        command.publish(JointState(name=robot.joint_names, position=q.tolist()))

    timer = client.node.create_timer(0.01, wander)     # new random target every 10 ms
    try:
        before = mean_mm(client.wait_for_status(contract.TEST_SET_STATUS,
                                                lambda s: s.level != s.STALE, timeout=10))
        results = client.set_parameters('/sim_arm', {'tool_offset': [0.4, 0.0, 0.0]})
        assert results[0].successful, results[0].reason
        jumped = client.wait_for_status(contract.TEST_SET_STATUS, lambda s: mean_mm(s) > 100.0,
                                        timeout=10)
        assert jumped.level == jumped.ERROR
        start = learned(client)        # frozen: nothing learned since the restart
        results = client.set_parameters('/learner', {'mode': 'n2_only'})
        assert results[0].successful, results[0].reason
        settled = client.wait_for_status(contract.TEST_SET_STATUS, lambda s: s.level != s.STALE
                                         and mean_mm(s) < 10.0, timeout=60)
        used = learned(client) - start   # counted after the fact: an upper bound
        print(f'tool 0.4 m: {before:.3f} mm -> {mean_mm(jumped):.1f} mm -> '
              f'{mean_mm(settled):.2f} mm after <= {used} n2_only samples')
        assert used <= 1000
    finally:
        client.node.destroy_timer(timer)
        client.node.destroy_publisher(command)


def test_bad_runtime_parameters_are_refused_and_change_nothing(graph):
    client = graph['client']
    for node, values in [('/sim_arm', {'tool_offset': [0.1, 0.2]}),
                         ('/sim_arm', {'encoder_offset': [0.1, 0.2]}),
                         ('/sim_arm', {'joint_state_rate_hz': 50.0}),
                         ('/learner', {'mode': 'sideways'}),
                         ('/learner', {'learning_rate': [0.5, 0.5, 0.5]}),
                         ('/learner', {'chains': 3})]:
        name = next(iter(values))
        old = client.get_parameters(node, [name])
        result = client.set_parameters(node, values)[0]
        assert not result.successful and result.reason, (node, values)
        assert client.get_parameters(node, [name]) == old


def _trained_model(path, **kwargs):
    robot = load_robot('paper5')
    decomp = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, 5)
    fit_offline(decomp, SimulatedArm(robot))
    save_model(path, decomp)
    return robot, decomp


def test_startup_failures_exit_non_zero(tmp_path):
    """A bad parameter or an unloadable model file: logged, exit status 1, never a start."""
    group = ProcessGroup(allocate_domain_id(), tmp_path)
    torn = tmp_path / 'torn.npz'
    _trained_model(torn)
    torn.write_bytes(torn.read_bytes()[:200])
    other = tmp_path / 'other.npz'
    robot = load_robot('paper8')
    save_model(other, make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, 3))
    alien = tmp_path / 'alien.npz'
    np.savez(alien, x=np.zeros(3))
    cases = [(SIM, {'joint_state_rate_hz': -1.0}, 'joint_state_rate_hz'),
             (SIM, {'robot': 'no_such_robot'}, 'robot'),
             (LEARNER, {'mode': 'sideways'}, 'mode'),
             (LEARNER, {**PAPER5, 'learner_type': 'gmm'}, 'offline only'),
             (LEARNER, {**PAPER5, 'model_path': str(torn)}, 'torn.npz'),
             (LEARNER, {**PAPER5, 'model_path': str(other)}, 'does not match'),
             (LEARNER, {**PAPER5, 'model_path': str(alien)}, 'not a kdecomp_ros model'),
             (EVALUATOR, {'test_size': 0}, 'test_size'),
             (EVALUATOR, {**PAPER5, 'test_set_bag': str(tmp_path / 'missing_bag')},
              'missing_bag')]
    handles = [(group.start(exe, params), why) for exe, params, why in cases]
    try:
        for handle, why in handles:
            assert handle.popen.wait(60) == 1, handle.log()
            assert 'cannot start' in handle.log() and why in handle.log(), handle.log()
    finally:
        group.stop_all()


def test_test_set_from_a_recorded_bag(tmp_path):
    """The evaluator's real-robot case: test set and ground truth from an MCAP bag."""
    from bag_helpers import write_pose_bag
    robot, decomp = _trained_model(tmp_path / 'model.npz')
    rng = np.random.default_rng(3)
    q = robot.random_configurations(50, rng)
    T = robot.fk(q)
    bag = tmp_path / 'bag'
    write_pose_bag(bag, robot.joint_names, q, T, 'base')
    expected = summarize(decomp.predict(q), T)['mean_mm']
    group = ProcessGroup(allocate_domain_id(), tmp_path)
    client = None
    try:
        group.start(LEARNER, {**PAPER5, 'model_path': str(tmp_path / 'model.npz'),
                              'mode': 'frozen'})
        # The bag holds unrelated configurations, not a trajectory: no joint speed limit.
        group.start(EVALUATOR, {**PAPER5, 'period': 0.5, 'test_set_bag': str(bag), **JUMPING})
        client = GraphClient(group.domain_id)
        status = client.wait_for_status(contract.TEST_SET_STATUS, lambda s: s.level != s.STALE,
                                        timeout=40)
        assert int(status_values(status)['n_test']) == 50
        assert abs(mean_mm(status) - expected) < 1e-3
    finally:
        if client:
            client.close()
        group.stop_all()


def test_the_offline_phase_service_answers_under_either_executor(tmp_path):
    # The service's coroutine runs on its own thread (ros/awaited_service.py) whichever
    # executor spins the learner; the module's graph runs the default, EventsExecutor.
    group = ProcessGroup(allocate_domain_id(), tmp_path)
    client = None
    try:
        group.start(SIM, {**FAST_ARM, 'executor': 'single'})
        group.start(LEARNER, {'grid': [3], 'executor': 'single', **JUMPING})
        client = GraphClient(group.domain_id)
        assert 'samples per chain [27, 9]' in run_offline_phase(client).message
    finally:
        if client:
            client.close()
        statuses = group.stop_all()
        print(group.logs())
    assert all(code == 0 for code in statuses.values()), statuses
