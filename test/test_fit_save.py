"""`kdecomp fit --save`: the saved model loads in the learner's session, or is refused."""

import json

from kdecomp_ros.calibration.config import SessionConfig
from kdecomp_ros.calibration.session import CalibrationSession
from kdecomp_ros.cli.main import main
from kdecomp_ros.core.metrics import summarize
from kdecomp_ros.core.model_io import ModelFileError
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.experiments.fit_adapt import evaluation_set
import numpy as np
import pytest

ROBOT = load_robot('paper5')


def _config(model_path, learner, **overrides) -> SessionConfig:
    values = {'joint_names': tuple(ROBOT.joint_names), 'joint_lower': tuple(ROBOT.lower),
              'joint_upper': tuple(ROBOT.upper), 'learner_type': learner, 'chains': 2,
              'grid': (3,), 'mode': 'frozen', 'model_path': str(model_path)}
    values.update(overrides)
    return SessionConfig(**values)


@pytest.mark.parametrize('learner', ['psom', 'trig'])
def test_saved_model_loads_in_the_session_with_the_reported_error(tmp_path, capsys, learner):
    path = tmp_path / 'model.npz'
    code = main(['fit', '--robot', 'paper5', '--learner', learner, '--grid', '3',
                 '--test-size', '200', '--save', str(path), '--json'])
    out, err = capsys.readouterr()
    assert code == 0 and err == ''
    session = CalibrationSession(_config(path, learner))
    assert session.trained
    q, T = evaluation_set(ROBOT, ROBOT, 200, 0)
    mean_mm = summarize(session.decomp.predict(q), T)['mean_mm']
    assert mean_mm == pytest.approx(json.loads(out)['mean_mm'], rel=1e-9)


@pytest.mark.parametrize('overrides, reason', [
    ({'joint_names': tuple(f'other_{i}' for i in range(5))}, 'joints'),
    ({'joint_upper': tuple(np.asarray(ROBOT.upper) + 0.1)}, 'other joint ranges'),
    ({'learner_type': 'psom'}, 'learner type trig'),
])
def test_saved_model_is_refused_by_a_mismatching_session(tmp_path, capsys, overrides, reason):
    path = tmp_path / 'model.npz'
    assert main(['fit', '--robot', 'paper5', '--learner', 'trig', '--grid', '3',
                 '--test-size', '10', '--save', str(path)]) == 0
    capsys.readouterr()
    with pytest.raises(ModelFileError, match=reason):
        CalibrationSession(_config(path, 'trig', **overrides))


def test_save_is_refused_for_dh_and_an_unwritable_path(tmp_path, capsys):
    assert main(['fit', '--robot', 'paper5', '--learner', 'dh', '--grid', '3',
                 '--save', str(tmp_path / 'm.npz')]) == 2
    assert 'not a learner model' in capsys.readouterr().err
    assert main(['fit', '--robot', 'paper5', '--learner', 'trig', '--grid', '3',
                 '--test-size', '10', '--save', str(tmp_path / 'missing' / 'm.npz')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('kdecomp: error:') and 'cannot write the model' in err
    assert len(err.strip().splitlines()) == 1
