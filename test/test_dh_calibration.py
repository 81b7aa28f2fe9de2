"""The parametric competitor: DH calibration, truths outside its model class, the CLI."""

import json
import subprocess
import sys

from kdecomp_ros.core.metrics import summarize
from kdecomp_ros.core.robot import load_robot, RobotFileError
from kdecomp_ros.experiments.dh_calibration import (calibrate_dh, DeformedRobot, load_truth,
                                                    robot_with_offsets)
from kdecomp_ros.experiments.fit_adapt import fit_experiment
import numpy as np
import pytest
import yaml


@pytest.fixture(scope='module')
def paper8():
    return load_robot('paper8')


def _offsets(robot, rng):
    n = robot.n
    return np.concatenate([rng.normal(0, 0.005, n), rng.normal(0, np.radians(1), n),
                           rng.normal(0, 0.005, n), rng.normal(0, np.radians(1), n),
                           [0.01, -0.02, 0.03]])


def test_recovers_perturbed_dh_offsets_on_a_clean_truth(paper8):
    rng = np.random.default_rng(0)
    x = _offsets(paper8, rng)
    truth = robot_with_offsets(paper8, x)
    q = paper8.random_configurations(60, rng)
    calib = calibrate_dh(paper8, q, truth.fk(q))
    n = paper8.n
    # a_n, d_n and the tool translation move the tool point in the same frame (a_n along
    # the tool's x, d_n along its y with alpha_n = 90 deg): only their combination is
    # identifiable, and the weak regularisation picks one split.  Every other offset (all
    # of a, alpha, d, theta of joints 1..n-1, alpha_n and theta_n) must come back.
    identifiable = np.ones(4 * n + 3, bool)
    identifiable[[n - 1, 3 * n - 1]] = False
    identifiable[4 * n:] = False
    assert np.abs(calib.offsets - x)[identifiable].max() < 1e-6
    q_test = paper8.random_configurations(500, rng)
    assert summarize(calib.predict(q_test), truth.fk(q_test))['mean_mm'] < 1e-3


def test_bent_tool_is_outside_dh_but_inside_trig(paper8):
    # A tool rotated 20 deg about its z axis: its x axis is no longer normal to the last
    # joint axis, which standard DH plus a tool translation cannot express.
    truth = DeformedRobot(paper8, tool_rotation=[0.0, 0.0, np.radians(20.0)])
    dh = fit_experiment(paper8, 'dh', grid='3', truth=truth, test_size=300)
    trig = fit_experiment(paper8, 'trig', grid='3', truth=truth, test_size=300)
    assert dh['samples'] == trig['samples'] == 162
    assert dh['mean_mm'] > 1.0
    assert trig['mean_mm'] < 1e-6


def test_joint_coupling_leaves_dh_at_millimetres(paper8):
    truth = DeformedRobot(paper8, coupling=[(2, 1, 0.05)])
    dh = fit_experiment(paper8, 'dh', grid='3', truth=truth, test_size=300)
    psom = fit_experiment(paper8, 'psom', grid='5', truth=truth, test_size=300)
    assert dh['mean_mm'] > 1.0
    assert psom['mean_mm'] < 0.5


def test_clean_truth_through_fit_experiment(paper8):
    truth = robot_with_offsets(paper8, _offsets(paper8, np.random.default_rng(1)))
    result = fit_experiment(paper8, 'dh', grid='3', truth=truth, test_size=300)
    assert result['learner'] == 'dh' and result['dh_success']
    assert result['mean_mm'] < 1e-3


def _truth_file(tmp_path, deformation):
    data = load_robot('paper5').to_dict()
    if deformation is not None:
        data['deformation'] = deformation
    path = tmp_path / 'truth.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def test_truth_files(tmp_path):
    robot = load_truth(str(_truth_file(tmp_path, None)))
    assert robot.n == 5
    deformed = load_truth(str(_truth_file(tmp_path, {
        'tool_rotation': [0.0, 0.1, 0.0], 'coupling': [{'joint': 'j3', 'source': 'j2',
                                                        'ratio': 0.1}]})))
    q = np.full(5, 0.2)
    q_eff = q.copy()
    q_eff[2] += 0.02
    expected = robot.fk(q_eff)
    assert not np.allclose(deformed.fk(q), expected)
    assert np.allclose(deformed.fk(q)[:3, 3], expected[:3, 3])
    for bad, message in (({'bend': 1}, 'unknown key'),
                         ({'tool_rotation': [0, 1]}, 'tool_rotation'),
                         ({'coupling': [{'joint': 'j9', 'source': 'j2', 'ratio': 1}]},
                          'joint names')):
        with pytest.raises(RobotFileError, match=message):
            load_truth(str(_truth_file(tmp_path, bad)))


def _kdecomp(*args):
    return subprocess.run([sys.executable, '-m', 'kdecomp_ros.cli.main', *args],
                          capture_output=True, text=True)


def test_cli_dh_with_truth(tmp_path):
    path = _truth_file(tmp_path, {'tool_rotation': [0.0, 0.0, 0.3]})
    out = _kdecomp('fit', '--robot', 'paper5', '--learner', 'dh', '--truth', str(path),
                   '--grid', '3', '--test-size', '200', '--json')
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result['learner'] == 'dh' and result['samples'] == 36
    assert result['mean_mm'] > 0.1


def test_cli_bad_truth_is_one_line_and_exit_2(tmp_path):
    path = _truth_file(tmp_path, {'bend': 1})
    out = _kdecomp('fit', '--robot', 'paper5', '--learner', 'dh', '--truth', str(path),
                   '--grid', '3')
    assert out.returncode == 2
    assert len(out.stderr.strip().splitlines()) == 1 and 'bend' in out.stderr
    out = _kdecomp('fit', '--robot', 'paper5', '--learner', 'trig', '--grid', '2')
    assert out.returncode == 2 and 'at least 3 nodes' in out.stderr
