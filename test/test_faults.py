"""
Faults on a live multi-process graph: kills, start orders, silent oracles, clock jumps.

Every fault is injected for real (SIGKILL of a node process, a node started late, a /clock
that jumps back) and the test asserts what the graph does about it: a service that answers
success=false with the reason, an evaluator that reports STALE instead of a number, a model
file that is always complete, a bag that is readable up to the last flush, a learner that
keeps learning after a clock restart.  docs/RELIABILITY.md tabulates the outcomes.
"""

import re
import signal
import subprocess
import sys
import textwrap
import threading
import time

from geometry_msgs.msg import PoseStamped
from kdecomp_ros import contract
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.metrics import summarize
from kdecomp_ros.core.model_io import load_model, save_model
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.graph.client import GraphClient
from kdecomp_ros.graph.processes import allocate_domain_id, ProcessGroup
from kdecomp_ros.recording.recover import needs_recovery, recover
from kdecomp_ros.ros import qos
from kdecomp_ros.ros.diagnostics import values_of as status_values
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

SIM = 'sim_arm'
LEARNER = 'learner'
EVALUATOR = 'evaluator'
RECORDER = 'recorder'
ROBOT = load_robot('paper5')
TEST_SIZE = 200
# About faults, not timing: an idealised arm that jumps to each target (an offline phase of
# ~5 s) with a pose of every joint state at its stamp, and a learner that takes such jumps.
SIM_PARAMS = {'joint_state_rate_hz': 50.0, 'max_joint_velocity': 0.0, 'tracker_rate_hz': 0.0}
# (and a short settle_time: the idealised arm is exactly at each target at once; its
# stamps are exact, so the offset is given, 0, and no pair waits for an estimate)
JUMPING = {'max_joint_speed': [1e4], 'settle_time': 0.05, 'estimate_time_offset': False}
# Started before sim_arm, the learner and evaluator get the robot it will publish by parameter.
DESCRIPTION = {'robot_description': ROBOT.description}
SETTLE_TIMEOUT = 2.0


def not_stale(status) -> bool:
    """Tell whether an evaluator status carries a measurement."""
    return status.level != status.STALE


def mean_mm(status) -> float:
    """Return the mean_mm value of an evaluator status."""
    return float(status_values(status)['mean_mm'])


def learner_values(client, predicate=lambda v: True, timeout=15.0) -> dict:
    """Return the values of the first fresh learner status satisfying predicate."""
    return status_values(client.wait_for_status(
        contract.LEARNER_STATUS, lambda s: predicate(status_values(s)), timeout=timeout))


def model_test_set_error(model_path) -> float:
    """Return the test-set mean error (mm) of a model file, computed with the core."""
    q = np.random.default_rng(0).uniform(ROBOT.lower, ROBOT.upper, size=(TEST_SIZE, ROBOT.n))
    return summarize(load_model(model_path).predict(q), ROBOT.fk(q))['mean_mm']


def kill(group, handle) -> None:
    """SIGKILL a node of the group and forget it."""
    handle.kill()
    handle.popen.wait(10)
    group.nodes.remove(handle)


def wait_for_arm(client, sim) -> None:
    """
    Wait until the sim_arm process `sim` runs and the learner pairs its two streams.

    Not by counting joint_command subscribers: a SIGKILLed sim_arm's stays on the graph
    until its DDS lease ends, and a restarted one can take seconds to start under load.
    """
    deadline = time.monotonic() + 60
    while 'joints at' not in sim.log():             # its last startup line
        assert time.monotonic() < deadline and sim.alive(), sim.log()
        time.sleep(0.1)
    # Pairs, not predictions: predicted_pose is answered only while someone subscribes.
    before = int(learner_values(client)[contract.KEY_PAIRS])
    learner_values(client, lambda v: int(v[contract.KEY_PAIRS]) > before, timeout=30)


def no_tracebacks(group) -> None:
    """Assert that no node wrote a Python traceback."""
    assert 'Traceback' not in group.logs(), group.logs()


class Wander:
    """A client timer that sends a new random joint target every `period` seconds."""

    def __init__(self, client, period=0.01, seed=5):
        rng = np.random.default_rng(seed)
        self.pub = client.node.create_publisher(JointState, 'joint_command', qos.COMMAND)
        self.client = client

        def step():
            q = ROBOT.random_configurations(1, rng)[0]
            self.pub.publish(JointState(name=ROBOT.joint_names, position=q.tolist()))
        self.timer = client.node.create_timer(period, step)

    def stop(self) -> None:
        """Stop sending targets."""
        self.client.node.destroy_timer(self.timer)
        self.client.node.destroy_publisher(self.pub)


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    """Yield a group and a client; every node still running at the end must stop with 0."""
    tmp = tmp_path_factory.mktemp('faults')
    group = ProcessGroup(allocate_domain_id(), tmp)
    client = GraphClient(group.domain_id)
    state = {'group': group, 'client': client, 'model_path': str(tmp / 'model.npz'),
             'tmp': tmp}
    yield state
    client.close()
    statuses = group.stop_all()
    print(group.logs())
    assert all(code == 0 for code in statuses.values()), statuses
    no_tracebacks(group)


def start_learner(graph, **params):
    """Start the learner of the module graph with its model file."""
    graph['learner'] = graph['group'].start(LEARNER, {
        'model_path': graph['model_path'], 'settle_timeout': SETTLE_TIMEOUT,
        'diagnostics_period': 0.5, **JUMPING, **DESCRIPTION, **params})
    return graph['learner']


def test_evaluator_started_first_reports_stale_for_each_silent_oracle(graph):
    group, client = graph['group'], graph['client']
    evaluator = group.start(EVALUATOR, {'period': 0.5, 'test_size': TEST_SIZE, **DESCRIPTION})
    both = client.wait_for_status(contract.TEST_SET_STATUS, timeout=40)
    assert both.level == both.STALE
    assert 'sim_arm/fk_query' in both.message and 'learner/fk_query' in both.message
    assert 'mean_mm' not in status_values(both)           # no fake number
    start_learner(graph)
    client.wait_for_node('/learner')
    only_sim = client.wait_for_status(
        contract.TEST_SET_STATUS, lambda s: 'learner' not in s.message, timeout=30)
    assert only_sim.level == only_sim.STALE and 'sim_arm/fk_query' in only_sim.message
    graph['sim'] = group.start(SIM, SIM_PARAMS)
    measured = client.wait_for_status(contract.TEST_SET_STATUS, not_stale, timeout=40)
    assert measured.level == measured.ERROR and mean_mm(measured) > 100.0   # untrained
    assert evaluator.alive()


def test_sim_arm_killed_mid_offline_phase_fails_cleanly_then_recovers(graph):
    group, client = graph['group'], graph['client']
    wait_for_arm(client, graph['sim'])
    future = client.call_async(Trigger, '/learner/start_offline_phase')
    learner_values(client, lambda v: v[contract.KEY_PHASE] == contract.PHASE_OFFLINE, timeout=10)
    time.sleep(1.0)
    assert not future.done(), 'the offline phase ended before the fault'
    kill(group, graph['sim'])
    killed = time.monotonic()
    # The phase waits settle_timeout for the observation it needs, then gives up.
    answer = client.wait_future(future, SETTLE_TIMEOUT + 15.0, 'start_offline_phase')
    waited = time.monotonic() - killed
    print(f'offline phase answered {waited:.2f} s after the kill: {answer.message}')
    assert not answer.success
    assert 'offline phase failed' in answer.message
    # Killed between targets or mid-move: either way the reason names the silent streams.
    assert re.search('no joint_states arrived|stopped publishing joint_states',
                     answer.message)
    assert 'after 0 observations' not in answer.message           # it was mid-phase
    values = learner_values(client, lambda v: v[contract.KEY_PHASE] != contract.PHASE_OFFLINE)
    assert values[contract.KEY_PHASE] == contract.PHASE_IDLE      # the untrained model is kept
    stale = client.wait_for_status(contract.TEST_SET_STATUS,
                                   lambda s: s.level == s.STALE, timeout=10)
    assert 'sim_arm/fk_query' in stale.message
    graph['sim'] = group.start(SIM, SIM_PARAMS)
    wait_for_arm(client, graph['sim'])
    answer = client.call(Trigger, '/learner/start_offline_phase', timeout=120)
    assert answer.success, answer.message
    assert 'total 150' in answer.message
    # The round in flight at the swap may still carry the old model's answer.
    status = client.wait_for_status(contract.TEST_SET_STATUS,
                                    lambda s: not_stale(s) and mean_mm(s) < 0.5, timeout=20)
    assert status.level == status.OK


def test_learner_killed_while_learning_and_saving_leaves_a_complete_model(graph):
    group, client = graph['group'], graph['client']
    path = graph['model_path']
    saved = client.call(Trigger, '/learner/save_model')
    assert saved.success, saved.message
    wander = Wander(client)
    rng = np.random.default_rng(1)
    try:
        for round_ in range(3):
            learner_values(client, lambda v: int(v[contract.KEY_SAMPLES_LEARNED]) > 0, timeout=20)
            # A burst of saves while online learning runs; the kill lands inside it.
            stop = threading.Event()

            def burst():
                while not stop.is_set():
                    try:
                        client.call_async(Trigger, '/learner/save_model', service_timeout=1.0)
                    except TimeoutError:
                        return
                    time.sleep(0.005)
            saver = threading.Thread(target=burst, daemon=True)
            saver.start()
            time.sleep(float(rng.uniform(0.3, 1.0)))
            kill(group, graph['learner'])
            stop.set()
            saver.join(5)
            model = load_model(path)                      # complete, never torn
            for chain in model.chains:
                assert np.all(np.isfinite(chain.to_arrays()['weights']))
            expected = model_test_set_error(path)
            start_learner(graph, mode='frozen')
            # The first round reported after the restart may still hold the killed
            # learner's answer (sent just before the kill, ahead of the last save by a few
            # samples: 3.6e-6 mm once): the restarted learner must come to the file's error
            # (TimeoutError naming the last status if it never does).
            try:
                status = client.wait_for_status(
                    contract.TEST_SET_STATUS, lambda s: not_stale(s)
                    and 'learner' not in s.message and abs(mean_mm(s) - expected) < 1e-6,
                    timeout=40)
            except TimeoutError as exc:
                # Seen once in CI (round 2), never here: say where every node was.
                for node in group.nodes:
                    node.dump_stacks()
                raise AssertionError(f'{exc}\n{group.logs()}') from exc
            print(f'round {round_}: file error {expected:.4f} mm, restarted learner '
                  f'{mean_mm(status):.4f} mm')
            # A request sent before DDS matched the new server is lost: ask again.
            for attempt in range(5):
                try:
                    results = client.set_parameters('/learner', {'mode': 'concurrent'},
                                                    timeout=4.0)
                    break
                except TimeoutError:
                    assert attempt < 4, 'the restarted learner never answered set_parameters'
            assert results[0].successful, results[0].reason
    finally:
        wander.stop()


def test_model_file_survives_sigkill_during_save(tmp_path):
    """Kill a process that rewrites a 5.7 MB model file in a loop: the file is always whole."""
    path = tmp_path / 'model.npz'
    script = textwrap.dedent(f"""
        import sys
        from kdecomp_ros.core.factory import make_decomposition
        from kdecomp_ros.core.model_io import save_model
        from kdecomp_ros.core.robot import load_robot
        robot = load_robot('paper5')
        decomp = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, 9,
                                    chains=1)
        version = 0
        while True:
            version += 1
            decomp.chains[0].weights[...] = version
            save_model({str(path)!r}, decomp)
            print(version, flush=True)
    """)
    rng = np.random.default_rng(2)
    torn_writes = 0
    for trial in range(6):
        proc = subprocess.Popen([sys.executable, '-c', script], stdout=subprocess.PIPE,
                                text=True)
        last = [int(proc.stdout.readline())]        # at least one complete save
        time.sleep(float(rng.uniform(0.05, 0.6)))
        proc.send_signal(signal.SIGKILL)
        last += [int(line) for line in proc.stdout.read().split()]
        proc.wait()
        leftovers = list(tmp_path.glob('.model.npz.*.tmp'))
        torn_writes += bool(leftovers)
        for leftover in leftovers:
            leftover.unlink()
        weights = load_model(path).chains[0].weights
        version = weights.flat[0]
        assert np.all(weights == version)
        # The file is the last save reported, or the one being written when killed.
        assert version in (last[-1], last[-1] + 1), (version, last[-1])
    print(f'{torn_writes} of 6 kills hit a write in progress')
    assert torn_writes > 0, 'no kill landed inside a write: the test proved nothing'


def test_bag_of_a_killed_recorder_is_readable_up_to_the_last_flush(tmp_path):
    group = ProcessGroup(allocate_domain_id(), tmp_path)
    client = GraphClient(group.domain_id)
    bag = tmp_path / 'bag'
    flush = 0.5
    try:
        recorder = group.start(RECORDER, {'output': str(bag), 'flush_period': flush,
                                          'discovery_period': 0.2, 'topics': ['joint_states']})
        pub = client.node.create_publisher(JointState, 'joint_states', qos.SAMPLES)
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() == 0:
            assert time.monotonic() < deadline, 'the recorder never subscribed'
            time.sleep(0.1)

        def send(first, count):
            for i in range(first, first + count):
                msg = JointState(name=['a'], position=[float(i)])
                msg.header.stamp = client.node.get_clock().now().to_msg()
                pub.publish(msg)
                time.sleep(0.002)
        send(0, 300)
        time.sleep(3 * flush)                      # flushed: must all survive
        send(300, 300)                             # killed right after: may be lost
        recorder.kill()
        recorder.popen.wait(10)
        group.nodes.remove(recorder)
    finally:
        client.close()
        group.stop_all()
    assert needs_recovery(bag)
    report = recover(bag, tmp_path / 'recovered')
    with AnyReader([tmp_path / 'recovered']) as reader:
        values = [reader.deserialize(raw, c.msgtype).position[0]
                  for c, _, raw in reader.messages()]
    print(f'recovered {len(values)} of 600 messages ({report.end})')
    assert len(values) >= 300
    assert values == [float(i) for i in range(len(values))]     # a prefix, in order


@pytest.fixture()
def sim_time_graph(tmp_path):
    """sim_arm and a trained learner on use_sim_time, with /clock from the test client."""
    decomp = make_decomposition('psom', ROBOT.joint_names, ROBOT.lower, ROBOT.upper, 5)
    fit_offline(decomp, SimulatedArm(ROBOT))
    save_model(tmp_path / 'model.npz', decomp)
    group = ProcessGroup(allocate_domain_id(), tmp_path)
    client = GraphClient(group.domain_id)
    clock = {'ns': 1000 * 10 ** 9}
    pub = client.node.create_publisher(Clock, '/clock', 10)

    def tick():                     # real-time factor 1: 5 ms of sim time every 5 ms
        clock['ns'] += 5_000_000
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(clock['ns'], 10 ** 9)
        pub.publish(msg)
    timer = client.node.create_timer(0.005, tick)
    group.start(SIM, {**SIM_PARAMS, 'joint_state_rate_hz': 100.0, 'use_sim_time': True})
    group.start(LEARNER, {'model_path': str(tmp_path / 'model.npz'), 'use_sim_time': True,
                          'diagnostics_period': 0.5, **JUMPING})
    wander = Wander(client, period=0.05)
    yield group, client, clock, tmp_path
    wander.stop()
    client.node.destroy_timer(timer)
    client.close()
    statuses = group.stop_all()
    print(group.logs())
    assert all(code == 0 for code in statuses.values()), statuses
    no_tracebacks(group)


def test_sim_time_and_a_clock_jump_back(sim_time_graph):
    group, client, clock, tmp = sim_time_graph
    seen = []
    client.node.create_subscription(PoseStamped, 'end_effector_pose',
                                    lambda m: seen.append(m.header.stamp.sec), qos.SAMPLES)
    first = learner_values(client, lambda v: int(v[contract.KEY_SAMPLES_LEARNED]) >= 100,
                           timeout=40)
    assert all(980 <= s <= clock['ns'] // 10 ** 9 + 1 for s in seen)     # sim, not wall time
    clock['ns'] -= 500 * 10 ** 9                     # the simulator restarts its clock
    jumped = learner_values(client, lambda v: int(v[contract.KEY_CLOCK_JUMPS]) >= 1, timeout=20)
    after = learner_values(client, lambda v: int(v[contract.KEY_SAMPLES_LEARNED])
                           >= int(jumped[contract.KEY_SAMPLES_LEARNED]) + 100, timeout=40)
    print('before the jump', first, '\nafter it', after)
    # Only the messages in flight at the jump can be lost (stamped before it, arriving after
    # it: future or out of order): at most half a second of both 100 Hz streams, even on a
    # loaded machine (15-22 seen there; a learner refusing the new epoch would lose all).
    lost = int(after[contract.KEY_SAMPLES_REJECTED]) - int(first[contract.KEY_SAMPLES_REJECTED])
    assert lost <= 100, after
    saved = client.call(Trigger, '/learner/save_model')
    assert saved.success, saved.message
    model = load_model(tmp / 'model.npz')
    q = ROBOT.random_configurations(200, np.random.default_rng(3))
    error = summarize(model.predict(q), ROBOT.fk(q))['mean_mm']
    assert np.isfinite(error) and error < 1.0, error     # learned from consistent pairs only
    assert all(h.alive() for h in group.nodes), group.logs()
