"""
Live: a learner overloaded by a 4 kHz driver sheds load (counted) with bounded latency.

A learner with a trained model in the namespace /arm1 (its status name must carry it),
fed for a few seconds by benchmarks/driver_load.py at 4 kHz joint states + a 250 Hz
tracker: more than one Python process answers one message at a time on this machine, so
it must drain its backlog and answer only the newest joint states of each batch.  Checked: the
status counts predictions_skipped, the learner still learns, and the answers arrive with
a latency (joint state stamp to receipt here) far below what a served-oldest-first
history gave (seconds).  Loose bounds only: the machine is shared.  Once with learning
on the thread that answers, once in the learner's learning process.
"""

from pathlib import Path
import sys
import time

from geometry_msgs.msg import PoseStamped
from kdecomp_ros import contract
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.model_io import save_model
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.graph.client import GraphClient
from kdecomp_ros.graph.processes import allocate_domain_id, ProcessGroup
from kdecomp_ros.ros import qos
from kdecomp_ros.ros.conversions import stamp_ns
from kdecomp_ros.ros.diagnostics import values_of as status_values
import numpy as np
import pytest

DRIVER = Path(__file__).resolve().parents[1] / 'benchmarks' / 'driver_load.py'
NAMESPACE = 'arm1'
SECONDS = 4.0
LATENCY_BOUND_S = 1.0


@pytest.mark.parametrize('learning', ['in_node', 'process'])
def test_overload_is_shed_counted_and_latency_stays_bounded(tmp_path, learning):
    robot = load_robot('paper5')
    decomp = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, 5)
    fit_offline(decomp, SimulatedArm(robot))
    save_model(tmp_path / 'model.npz', decomp)
    group = ProcessGroup(allocate_domain_id(), tmp_path)
    client = GraphClient(group.domain_id)
    answers = []
    client.node.create_subscription(
        PoseStamped, f'/{NAMESPACE}/learner/predicted_pose',
        lambda msg: answers.append((stamp_ns(msg.header.stamp), time.time_ns())),
        qos.SAMPLE_SUBSCRIPTION)
    status_name = contract.status_name(contract.LEARNER_NODE, contract.STATUS_LEARNER,
                                       f'/{NAMESPACE}')
    try:
        # The load's stamps are capture times: the offset is given (0), not estimated, so
        # no pair waits for an estimate (calibration/timing_gate.py).
        learner = group.start('learner', {'model_path': str(tmp_path / 'model.npz'),
                                          'robot_description': robot.description,
                                          'estimate_time_offset': False,
                                          'learning': learning},
                              namespace=f'/{NAMESPACE}')
        client.wait_for_status(status_name, timeout=60)
        driver = group.start('driver_load', executable=sys.executable, args=[
            str(DRIVER), '--joint-rate', '4000', '--pose-rate', '250',
            '--seconds', str(SECONDS), '--namespaces', NAMESPACE])
        assert driver.popen.wait(timeout=SECONDS + 120) == 0, driver.log()
        time.sleep(2.0)                         # answers still on their way count, late
        assert learner.alive(), learner.log_tail()
        values = status_values(client.wait_for_status(
            status_name, lambda s: int(status_values(s)[contract.KEY_PREDICTIONS]) > 0,
            timeout=10))
    finally:
        client.close()
        statuses = group.stop_all()
        print(group.logs())                     # shown only when something failed
    assert all(code == 0 for code in statuses.values()), statuses
    assert status_name == f'{NAMESPACE}/learner: learner'
    assert int(values[contract.KEY_PREDICTIONS_SKIPPED]) > 0, values
    assert int(values[contract.KEY_SAMPLES_LEARNED]) > 0, values
    assert answers, 'no predicted_pose received'
    latency = np.array([received - stamp for stamp, received in answers]) / 1e9
    assert np.percentile(latency, 99) < LATENCY_BOUND_S, np.percentile(latency, [50, 99])
