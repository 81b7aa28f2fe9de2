"""`kdecomp fit --bag --learner psom`: the grid observations of a recorded offline phase."""

import json

from kdecomp_ros.cli.main import main
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.metrics import summarize
from kdecomp_ros.core.model_io import load_model
from kdecomp_ros.core.recipes import recipe_rng, RecordingArm, train_offline
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.experiments.motion import Motion, motion_stream
import numpy as np
import pytest
from stream_bag import write_stream_bag

ROBOT = load_robot('paper5')
HZ = 1000                       # joint states; poses every POSE_EVERY-th sample
POSE_EVERY = 17                 # ~60 Hz
LAG_MS = 10.0
SPEED = 1.0                     # rad/s between targets
DWELL_S = 0.5                   # the learner commands the next target once settled
RESIDUAL = 5e-5                 # rad: the controller misses each node by this, per joint
START_NS = 10 ** 18


def _trained_live(grid='3'):
    """Return the psom model trained on the true robot and the configurations it visited."""
    model = make_decomposition('psom', ROBOT.joint_names, ROBOT.lower, ROBOT.upper, grid)
    recorder = RecordingArm(SimulatedArm(ROBOT))
    train_offline(model, recorder, recipe_rng(0))
    return model, recorder.observations()[0]


def _phase_then_work(targets, online_s, seed=3):
    """Return q (M, n) at HZ: the offline phase's moves and dwells, then trajectory motion."""
    rng = np.random.default_rng(seed)
    pieces, q = [], targets[0]
    for target in targets:
        steps = max(int(np.max(np.abs(target - q)) / SPEED * HZ), 1)
        pieces.append(q + np.linspace(0, 1, steps, endpoint=False)[:, None] * (target - q))
        settled = target + RESIDUAL * rng.choice([-1.0, 1.0], size=len(target))
        pieces.append(np.tile(settled, (int(DWELL_S * HZ), 1)))
        q = settled
    motion = Motion(kind='trajectory', sample_hz=HZ)
    _, work = motion_stream(motion, ROBOT, int(online_s * HZ), rng)
    steps = int(np.max(np.abs(work[0] - q)) / SPEED * HZ)
    pieces.append(q + np.linspace(0, 1, steps, endpoint=False)[:, None] * (work[0] - q))
    pieces.append(work)
    return np.concatenate(pieces)


def _bag(path, q):
    t_ns = START_NS + np.arange(len(q)) * (10 ** 9 // HZ)
    rows = np.arange(0, len(q), POSE_EVERY)
    write_stream_bag(path, ROBOT.joint_names, t_ns, q, t_ns[rows] + int(LAG_MS * 1e6),
                     ROBOT.fk(q[rows]))
    return path


@pytest.fixture(scope='module')
def phase_bag(tmp_path_factory):
    live, targets = _trained_live()
    return live, _bag(tmp_path_factory.mktemp('phase') / 'run', _phase_then_work(targets, 20.0))


def _fit(capsys, *argv):
    code = main(['fit', *argv, '--json'])
    out, err = capsys.readouterr()
    return code, (json.loads(out) if code == 0 else None), err


def test_psom_is_trained_again_on_the_recorded_offline_phase(phase_bag, tmp_path, capsys):
    live, bag = phase_bag
    saved = tmp_path / 'psom.npz'
    code, result, err = _fit(capsys, '--robot', 'paper5', '--bag', str(bag), '--learner',
                             'psom', '--save', str(saved))
    assert code == 0, err
    # The grid is found in the bag; every configuration of Algorithms 1-2 was observed.
    assert result['grid'] == [[3, 3, 3], [3, 3]]
    assert result['samples'] == 27 + 9
    assert abs(result['pose_time_offset_ms'] - LAG_MS) < 2.0
    assert result['largest_residual_rad'] == pytest.approx(RESIDUAL, rel=1e-6)
    # The model is the one trained live on the nodes, up to the correction of each pose to
    # its node with the grid-3 model's derivative (measured: 0.018 mm at most; the poses
    # as measured, 5e-5 rad from their nodes, gave up to 0.21 mm).
    q = ROBOT.random_configurations(300, np.random.default_rng(9))
    assert summarize(load_model(saved).predict(q), live.predict(q))['max_mm'] < 0.05
    # Scored on held-out pairs of the work after the phase: grid-3 PSOM accuracy.
    live_error = summarize(live.predict(q), ROBOT.fk(q))['mean_mm']
    assert 0.3 * live_error < result['mean_mm'] < 3.0 * live_error


def test_a_grid_the_phase_did_not_visit_is_refused(phase_bag, capsys):
    _, bag = phase_bag
    assert main(['fit', '--robot', 'paper5', '--bag', str(bag), '--learner', 'psom',
                 '--grid', '4']) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert 'no settled observation of' in err and 'no recorded offline phase' in err
