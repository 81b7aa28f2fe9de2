"""
The learner on a real set-up's streams: an outside driver and tracker, not sim_arm.

kdecomp_ros.graph.outside_rig stands in for a 6-DoF arm (puma560): joint_states at 500 Hz
in the driver's own name order with a gripper joint among them, a best-effort tracker at
120 Hz stamped on arrival, 8 ms after capture, 3 % of its frames lost, 0.2 mm noise.  The
learner is told none of that timing (pose_time_offset 0).  One graph, in order:

1. the offline phase (trig, grid 3, commanded by joint_trajectory) succeeds and the model
   is below 0.5 mm mean on the evaluator's test set;
2. with the arm moving along a smooth trajectory, the learner's time-offset estimate is
   within 1 ms of the 8 ms delay, and the evaluator's online error pairs
   learner/sample_prediction with the poses;
3. a second joint_states source (valid-looking states at one fixed configuration, 100 Hz)
   while the learner learns online leaves the test-set error within 1.5x, and the
   learner's status names it (WARN second_joint_states_source).  The rates are
   small (0.005): online learning of 0.2 mm noisy poses at the default rates degrades the
   model by itself (the issue "Online learning that survives real robot motion"), which
   would hide what is measured; at 0.005 a learned stray would still cost mm (without
   the graph: 0.05 mm drift from noise alone, 4.6 mm with every fifth pair a stray).

The graph runs twice: learning on the learner's thread (`learning: in_node`) and in its
learning process (`learning: process`).  Timing assertions are loose (a loaded 2-core
machine): only results are checked.
"""

import re
import time

from kdecomp_ros import contract
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.graph.client import GraphClient
from kdecomp_ros.graph.motion import smooth_configuration
from kdecomp_ros.graph.processes import allocate_domain_id, ProcessGroup
from kdecomp_ros.ros import qos
from kdecomp_ros.ros.diagnostics import values_of
import pytest
from sensor_msgs.msg import JointState

RIG = 'kdecomp_ros.graph.outside_rig'
ROBOT = load_robot('puma560')
DELAY = 0.008
# The workspace calibrated: +-0.6 rad around the middle of every joint range.
MIDDLE = (ROBOT.lower + ROBOT.upper) / 2
LOWER, UPPER = MIDDLE - 0.6, MIDDLE + 0.6
# No sim_arm to publish the robot: the learner and evaluator get its description by parameter.
JOINTS = {'robot_description': ROBOT.description, 'joint_names': ROBOT.joint_names,
          'joint_lower': LOWER.tolist(), 'joint_upper': UPPER.tolist()}


def mean_mm(status) -> float:
    """Return the mean_mm value of an evaluator status."""
    return float(values_of(status)['mean_mm'])


def test_error(client, since: float) -> float:
    """Return the mean error of the second fresh, complete test-set status after `since`."""
    # The round in flight at `since` (a model swap, a stray started) may still carry the old
    # model's answer: the next round is asked after it.
    client.wait_for_status(contract.TEST_SET_STATUS, lambda s: s.level != s.STALE,
                           timeout=30, since=since)
    status = client.wait_for_status(contract.TEST_SET_STATUS, lambda s: s.level != s.STALE,
                                    timeout=30)
    return mean_mm(status)


test_error.__test__ = False          # a helper, not a test


class Wander:
    """Command the arm along a smooth trajectory inside the workspace (targets at 50 Hz)."""

    def __init__(self, client: GraphClient, seed: int = 0):
        self.pub = client.node.create_publisher(JointState, contract.JOINT_COMMAND,
                                                qos.COMMAND)
        self.client, self.seed, self.start = client, seed, time.monotonic()
        self.timer = client.node.create_timer(0.02, self._tick)

    def _tick(self) -> None:
        q = smooth_configuration(LOWER, UPPER, time.monotonic() - self.start, self.seed,
                                 frequency=(0.1, 0.25))
        self.pub.publish(JointState(name=ROBOT.joint_names, position=q.tolist()))

    def stop(self) -> None:
        self.client.node.destroy_timer(self.timer)
        self.client.node.destroy_publisher(self.pub)


@pytest.fixture(scope='module', params=['in_node', 'process'])
def rig(tmp_path_factory, request):
    # Each test once with learning on the learner's thread, once in its learning process.
    tmp = tmp_path_factory.mktemp('real_streams')
    group = ProcessGroup(allocate_domain_id(), tmp)
    group.start('outside_rig', {'robot': 'puma560', 'tracker_stamp': 'receive',
                                'tracker_delay': DELAY, 'joint_speed': 1.5}, module=RIG)
    group.start('learner', {**JOINTS, 'learner_type': 'trig', 'grid': [3], 'mode': 'frozen',
                            'command_type': 'joint_trajectory', 'command_speed': 1.5,
                            'settle_timeout': 10.0, 'learning': request.param})
    group.start('evaluator', {**JOINTS, 'period': 1.0, 'test_size': 300})
    client = GraphClient(group.domain_id)
    yield {'group': group, 'client': client, 'tmp': tmp}
    client.close()
    statuses = group.stop_all()
    print(group.logs())      # pytest shows it only when something failed
    assert all(code == 0 for code in statuses.values()), statuses


def test_offline_phase_on_real_streams(rig):
    client = rig['client']
    client.wait_for_node('/learner')
    ok, message = client.trigger('/learner/start_offline_phase', timeout=400)
    assert ok, message
    per_target = float(re.search(r'([0-9.]+) s per target', message).group(1))
    error = test_error(client, time.monotonic())
    print(f'offline phase: {message}; test set {error:.3f} mm; {per_target:.2f} s per target')
    assert error < 0.5
    values = values_of(client.wait_for_status(contract.LEARNER_STATUS, timeout=10))
    # The gripper joint is ignored, not refused; the best-effort tracker is received.
    assert not any(k.startswith(contract.rejected_key('')) and 'names' in k for k in values)
    assert int(values[contract.KEY_PAIRS]) > 0


def test_time_offset_is_estimated_on_a_moving_arm(rig):
    client = rig['client']
    wander = Wander(client)
    try:
        status = client.wait_for_status(
            contract.LEARNER_STATUS,
            lambda s: values_of(s).get(contract.KEY_TIME_OFFSET_ESTIMATED) == 'True',
            timeout=300)              # loose: a loaded machine drops pairs the fit needs
        offset = float(values_of(status)[contract.KEY_TIME_OFFSET_MS])
        online = client.wait_for_status(contract.ONLINE_STATUS, lambda s: s.level != s.STALE,
                                        timeout=60, since=time.monotonic() + 3.0)
        print(f'time offset {offset:.3f} ms (tracker delay {DELAY * 1e3:g} ms); online '
              f'{mean_mm(online):.3f} mm over {values_of(online)[contract.N_TEST]} pairs')
        assert abs(offset - DELAY * 1e3) < 1.0
        assert mean_mm(online) < 2.0
    finally:
        wander.stop()


def test_a_second_joint_states_source_is_harmless(rig):
    # Online learning on noisy poses moves the model by itself; the control period (the
    # same motion without the stray source) tells that apart from what the stray does.
    client, group = rig['client'], rig['group']
    results = client.set_parameters('/learner', {'mode': 'n2_only'})
    assert results[0].successful, results[0].reason
    wander = Wander(client, seed=1)
    stray = None
    try:
        time.sleep(12.0)
        control = test_error(client, time.monotonic())
        stray = group.start('stray', {'robot': 'puma560', 'stray_rate_hz': 100.0,
                                      'stray_position': (MIDDLE + 0.3).tolist()}, module=RIG)
        time.sleep(12.0)
        after = test_error(client, time.monotonic())
        named = client.wait_for_status(
            contract.LEARNER_STATUS,
            lambda s: contract.CONDITION_SECOND_JOINT_SOURCE in s.message, timeout=10)
    finally:
        if stray is not None:
            stray.stop()
        wander.stop()
        client.set_parameters('/learner', {'mode': 'frozen'})
    values = values_of(client.wait_for_status(contract.LEARNER_STATUS, timeout=10))
    refused = int(values.get(contract.rejected_key('joint_speed'), 0))
    print(f'stray source: {control:.3f} mm without it -> {after:.3f} mm with it, {refused} '
          f'states refused, {values[contract.KEY_SAMPLES_LEARNED]} learned')
    assert refused > 0 and named.level == named.WARN
    assert after < 1.5 * control
