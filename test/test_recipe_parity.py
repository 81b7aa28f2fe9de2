"""
One recipe per learner: the learner node's offline phase and `kdecomp fit` train alike.

The node runs its offline phase against a noise-free sim_arm (its realistic tracker: 120 Hz,
late, stamped on arrival, lossy); `kdecomp fit` trains the same robot, grid and seed on a
simulated arm.  Both models are scored on the test set `kdecomp fit --seed` reports
(experiments.fit_adapt.evaluation_set): the means agree to 1e-6 mm, for psom and trig.
"""

from kdecomp_ros import contract
from kdecomp_ros.core.metrics import summarize
from kdecomp_ros.core.model_io import load_model
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.experiments.fit_adapt import evaluation_set, fit_experiment
from kdecomp_ros.graph.client import GraphClient
from kdecomp_ros.graph.processes import allocate_domain_id, ProcessGroup
import pytest
from std_srvs.srv import Trigger

ROBOT = 'paper5'
SEED = 3
# Jumping to each target keeps the phase short; the settling window still has to fill.
JUMPING_ARM = {'max_joint_velocity': 0.0}
JUMPING = {'max_joint_speed': [1e4]}


@pytest.mark.parametrize('learner, grid', [('psom', 3), ('trig', 3)])
def test_node_offline_phase_equals_kdecomp_fit(tmp_path, learner, grid):
    group = ProcessGroup(allocate_domain_id(), tmp_path)
    model_path = str(tmp_path / 'model.npz')
    group.start('sim_arm', {'robot': ROBOT, **JUMPING_ARM})
    group.start('learner', {'learner_type': learner, 'grid': [grid], 'seed': SEED,
                            'model_path': model_path, 'mode': 'frozen', **JUMPING})
    client = GraphClient(group.domain_id)
    try:
        client.wait_for_status(contract.LEARNER_STATUS, timeout=60)
        success, message = client.trigger(f'/{contract.LEARNER_NODE}/start_offline_phase',
                                          timeout=300)
        assert success, message
        saved = client.call(Trigger, f'/{contract.LEARNER_NODE}/save_model')
        assert saved.success, saved.message
    finally:
        client.close()
        statuses = group.stop_all()
        print(group.logs())
    assert all(code == 0 for code in statuses.values()), statuses

    robot = load_robot(ROBOT)
    q_test, T_test = evaluation_set(robot, robot, 1000, SEED)
    node_mm = summarize(load_model(model_path).predict(q_test), T_test)
    cli = fit_experiment(robot, learner=learner, grid=str(grid), seed=SEED)
    assert abs(node_mm['mean_mm'] - cli['mean_mm']) <= 1e-6, (node_mm, cli)
