"""`kdecomp fit --bag`: calibrate from a recorded bag of normal operation (no live graph)."""

import json
import shutil

from kdecomp_ros.cli.main import main
from kdecomp_ros.core.metrics import summarize
from kdecomp_ros.core.model_io import load_model
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.experiments.motion import Motion, motion_stream
import numpy as np
import pytest
from stream_bag import write_stream_bag

ROBOT = load_robot('paper5')
# A fine time grid the two streams are drawn from: joints at 1 kHz, poses at 60 Hz.  The
# simulated joints stop dead at their targets, so joint samples far apart would make the
# interpolated pairs wrong by mm at each stop; a fast driver keeps that below the checks.
GRID_HZ, JOINT_EVERY, POSE_EVERY = 3000, 3, 50
SECONDS = 40.0
LAG_MS = 10.0
START_NS = 10 ** 18


def _streams(truth=ROBOT, seconds=SECONDS, seed=4):
    """Return joint stamps, q and pose stamps, poses of an arm moving along trajectories."""
    motion = Motion(kind='trajectory', sample_hz=GRID_HZ)
    _, q = motion_stream(motion, ROBOT, int(seconds * GRID_HZ), np.random.default_rng(seed))
    t_ns = START_NS + np.arange(len(q)) * (10 ** 9 // GRID_HZ)
    pose_rows = np.arange(0, len(q), POSE_EVERY)
    # Dropped frames: every 7th pose is missing.
    pose_rows = pose_rows[np.arange(len(pose_rows)) % 7 != 3]
    joint_rows = np.arange(0, len(q), JOINT_EVERY)
    return (t_ns[joint_rows], q[joint_rows],
            t_ns[pose_rows] + int(LAG_MS * 1e6), truth.fk(q[pose_rows]))


def _driver_bag(path, truth=ROBOT, names=None, **kwargs):
    """Write the streams as a driver does: its own joint order plus a gripper joint."""
    joint_ns, q, pose_ns, T = _streams(truth, **kwargs)
    names = list(ROBOT.joint_names) if names is None else names
    order = names[::-1] + ['gripper_finger']
    q_driver = np.hstack([q[:, ::-1], np.full((len(q), 1), 0.02)])
    write_stream_bag(path, order, joint_ns, q_driver, pose_ns, T)
    return path


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return _driver_bag(tmp_path_factory.mktemp('bag') / 'run')


def _fit(capsys, *argv):
    code = main(['fit', *argv, '--json'])
    out, err = capsys.readouterr()
    return code, (json.loads(out) if code == 0 else None), err


def test_trig_from_a_bag_with_the_given_offset_is_exact_on_held_out_blocks(
        bag, tmp_path, capsys):
    model = tmp_path / 'model.npz'
    code, result, err = _fit(capsys, '--robot', 'paper5', '--bag', str(bag), '--learner',
                             'trig', '--pose-time-offset', str(LAG_MS), '--save', str(model))
    assert code == 0, err
    assert result['pose_time_offset_ms'] == LAG_MS
    # About a fifth of the pairs held out, by time blocks.
    assert 0.15 < result['test_size'] / result['pairs'] < 0.25
    assert result['samples'] + result['test_size'] == result['pairs']
    assert result['mean_mm'] < 1e-2
    # The saved model is the robot, anywhere in the ranges (not only where it moved).
    q = ROBOT.random_configurations(300, np.random.default_rng(9))
    assert summarize(load_model(model).predict(q), ROBOT.fk(q))['mean_mm'] < 1e-2


def test_trig_from_a_bag_estimates_the_tracker_lag(bag, capsys):
    code, result, err = _fit(capsys, '--robot', 'paper5', '--bag', str(bag))
    assert code == 0, err
    assert result['learner'] == 'trig'
    assert abs(result['pose_time_offset_ms'] - LAG_MS) < 1.0
    assert result['mean_mm'] < 0.1


def test_dh_from_a_bag_writes_a_calibrated_robot(tmp_path, capsys):
    truth = ROBOT.with_encoder_offset(np.radians(0.5))
    path = _driver_bag(tmp_path / 'run', truth=truth, seconds=20.0)
    out = tmp_path / 'calibrated.yaml'
    code, result, err = _fit(capsys, '--robot', 'paper5', '--bag', str(path), '--learner', 'dh',
                             '--pose-time-offset', str(LAG_MS), '--save', str(out))
    assert code == 0, err
    assert result['mean_mm'] < 0.01
    q = ROBOT.random_configurations(300, np.random.default_rng(9))
    assert summarize(load_robot(str(out)).fk(q), truth.fk(q))['mean_mm'] < 0.01
    assert summarize(ROBOT.fk(q), truth.fk(q))['mean_mm'] > 1.0


def test_an_unfinalised_bag_is_recovered(bag, tmp_path, capsys):
    path = shutil.copytree(bag, tmp_path / 'run')
    (path / 'metadata.yaml').unlink()
    code, result, err = _fit(capsys, '--robot', 'paper5', '--bag', str(path),
                             '--pose-time-offset', str(LAG_MS))
    assert code == 0, err
    assert 'recovered' in err and result['mean_mm'] < 1e-2


def _one_line_error(capsys, *argv) -> str:
    return _one_line_error_of(capsys, 'fit', *argv)


def test_bad_bags_and_options_are_one_line(bag, tmp_path, capsys):
    assert 'another robot' in _one_line_error(
        capsys, '--robot', 'paper5', '--bag', str(_driver_bag(
            tmp_path / 'other', names=[f'other_{i}' for i in range(5)], seconds=5.0)))
    joint_ns, q, pose_ns, T = _streams(seconds=5.0)
    write_stream_bag(tmp_path / 'no_poses', ROBOT.joint_names, joint_ns, q, pose_ns, T,
                     poses_topic='/tracker/other_pose')
    assert 'end_effector_pose' in _one_line_error(
        capsys, '--robot', 'paper5', '--bag', str(tmp_path / 'no_poses'))
    write_stream_bag(tmp_path / 'no_joints', ROBOT.joint_names, joint_ns, q, pose_ns, T,
                     joints_topic='/driver/positions')
    assert 'needs exactly one joint_states topic' in _one_line_error(
        capsys, '--robot', 'paper5', '--bag', str(tmp_path / 'no_joints'))
    # Poses all before the first joint state: nothing to pair.
    write_stream_bag(tmp_path / 'apart', ROBOT.joint_names, joint_ns + 10 ** 11, q,
                     pose_ns, T)
    assert 'no joint_states/end_effector_pose pairs' in _one_line_error(
        capsys, '--robot', 'paper5', '--bag', str(tmp_path / 'apart'))
    assert 'cannot read the bag' in _one_line_error(
        capsys, '--robot', 'paper5', '--bag', str(tmp_path / 'missing'))
    for option in (['--truth', 'paper5'], ['--noise-position-mm', '1'], ['--test-size', '9']):
        assert 'not used with --bag' in _one_line_error(
            capsys, '--robot', 'paper5', '--bag', str(bag), *option)
    assert 'recorded offline phase' in _one_line_error(
        capsys, '--robot', 'paper5', '--bag', str(bag), '--learner', 'psom')
    assert '--grid is required' in _one_line_error(capsys, '--robot', 'paper5')


def test_a_time_range_of_the_bag_is_fitted_alone(bag, capsys):
    code, whole, err = _fit(capsys, '--robot', 'paper5', '--bag', str(bag),
                            '--pose-time-offset', str(LAG_MS))
    assert code == 0, err
    code, half, err = _fit(capsys, '--robot', 'paper5', '--bag', str(bag),
                           '--pose-time-offset', str(LAG_MS), '--start', '10', '--end', '30')
    assert code == 0, err
    assert 0.4 < half['pairs'] / whole['pairs'] < 0.6
    assert half['mean_mm'] < 1e-2
    assert 'no joint_states or no end_effector_pose between' in _one_line_error(
        capsys, '--robot', 'paper5', '--bag', str(bag), '--start', '100')
    assert 'must be before --end' in _one_line_error(
        capsys, '--robot', 'paper5', '--bag', str(bag), '--start', '30', '--end', '10')
    assert 'only with --bag' in _one_line_error(
        capsys, '--robot', 'paper5', '--grid', '3', '--start', '1')


def test_evaluate_writes_error_plots_and_report(bag, tmp_path, capsys):
    model = tmp_path / 'model.npz'
    assert main(['fit', '--robot', 'paper5', '--bag', str(bag), '--pose-time-offset',
                 str(LAG_MS), '--save', str(model)]) == 0
    capsys.readouterr()
    out = tmp_path / 'evaluation'
    assert main(['evaluate', str(model), str(bag), '--out', str(out)]) == 0
    printed = capsys.readouterr().out
    mean_mm = float(printed.split('mean ')[1].split(' mm')[0])
    assert mean_mm < 1e-2
    for name in ('report.md', 'error_vs_time.png', 'error_vs_joints.png'):
        assert (out / name).stat().st_size > 0
    assert 'mean_mm' in (out / 'report.md').read_text()
    assert 'cannot read the model' in _one_line_error_of(
        capsys, 'evaluate', str(tmp_path / 'none.npz'), str(bag), '--out', str(out))
    assert 'another robot' in _one_line_error_of(
        capsys, 'evaluate', str(model), str(_driver_bag(
            tmp_path / 'other', names=[f'other_{i}' for i in range(5)], seconds=5.0)),
        '--out', str(out))


def _one_line_error_of(capsys, *argv) -> str:
    assert main(list(argv)) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    return err
