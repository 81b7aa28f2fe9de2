"""User-input errors are one line (node exit 1, CLI exit 2); anything else keeps its traceback."""

from kdecomp_ros.analysis.bag_data import read_bag
from kdecomp_ros.calibration.bag_test_set import read_test_set
from kdecomp_ros.cli import fit
from kdecomp_ros.cli.main import main
from kdecomp_ros.core.model_io import load_model
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.errors import UserFileError, UserInputError
from kdecomp_ros.recording.bag_writer import BagWriter
from kdecomp_ros.recording.recover import recover
from kdecomp_ros.ros.params import ParameterError
from kdecomp_ros.ros.spin import run_node
import pytest


def test_every_user_file_problem_is_a_user_input_error(tmp_path):
    missing = tmp_path / 'missing'
    junk = tmp_path / 'junk.npz'
    junk.write_bytes(b'not a zip archive')
    existing = tmp_path / 'existing_bag'
    existing.mkdir()
    cases = [lambda: load_robot(str(tmp_path / 'robot.yaml')),
             lambda: load_model(junk),
             lambda: read_bag(missing),
             lambda: read_test_set(missing, ['j1'], 'base'),
             lambda: recover(existing, tmp_path / 'out'),
             lambda: BagWriter(existing)]
    for case in cases:
        with pytest.raises(UserInputError):
            case()


def test_cli_user_input_error_is_one_line_and_exit_2(capsys, tmp_path):
    blocker = tmp_path / 'a_file'
    blocker.write_text('')
    code = main(['reproduce', 'table1', '--quick', '--out', str(blocker / 'out')])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith('kdecomp: error: ') and len(err.strip().splitlines()) == 1
    assert 'a_file' in err


@pytest.mark.parametrize('internal', [ValueError('bad shape in numpy'), OSError(5, 'EIO')])
def test_cli_internal_error_keeps_its_traceback(monkeypatch, internal):
    def broken(*args, **kwargs):
        raise internal
    monkeypatch.setattr(fit, 'fit_experiment', broken)
    with pytest.raises(type(internal)):
        main(['fit', '--robot', 'paper5', '--grid', '3'])


def test_cli_rejected_setting_from_the_core_is_user_input(capsys):
    code = main(['fit', '--robot', 'paper5', '--learner', 'trig', '--grid', '2'])
    err = capsys.readouterr().err
    assert code == 2 and 'at least 3 nodes' in err and len(err.strip().splitlines()) == 1


def test_node_user_input_error_exits_1(caplog):
    def make_node():
        raise ParameterError('parameter rate_hz: -1.0 is outside (0.0, 10000.0]')
    assert run_node(make_node, 'errors_test', args=[]) == 1


def test_node_user_file_error_exits_1():
    def make_node():
        raise UserFileError('/nowhere/model.npz: cannot read: No such file or directory')
    assert run_node(make_node, 'errors_test', args=[]) == 1


@pytest.mark.parametrize('internal', [ValueError('operands could not be broadcast'),
                                      OSError(5, 'EIO')])
def test_node_internal_error_keeps_its_traceback(internal):
    def make_node():
        raise internal
    with pytest.raises(type(internal)):
        run_node(make_node, 'errors_test', args=[])
