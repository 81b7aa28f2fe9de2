"""The `kdecomp fit` / `kdecomp adapt` command line: JSON keys and one-line errors."""

import json
import subprocess
import sys

from kdecomp_ros.cli.main import main
import pytest


DESIGN_KEYS = {'robot', 'learner', 'chains', 'split', 'grid', 'samples', 'test_size',
               'mean_mm', 'std_mm', 'q95_mm', 'max_mm', 'mean_deg', 'q95_deg', 'fit_seconds'}


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_fit_json_has_the_design_keys(capsys):
    code, out, err = _run(capsys, 'fit', '--robot', 'paper8', '--learner', 'psom', '--grid', '4',
                          '--json')
    assert code == 0 and err == ''
    result = json.loads(out)
    assert DESIGN_KEYS <= set(result)
    assert result['samples'] == 513 and result['test_size'] == 1000
    assert 2.8 <= result['mean_mm'] <= 6.3


def test_fit_table_mixed_grid_and_single_chain(capsys):
    code, out, _ = _run(capsys, 'fit', '--robot', 'paper5', '--grid', '3,3,4,4,5',
                        '--chains', '1', '--test-size', '100')
    assert code == 0
    table = dict(line.split(None, 1) for line in out.splitlines())
    assert table['samples'] == '720'       # 3 * 3 * 4 * 4 * 5 nodes, one network
    assert table['chains'] == '1'
    assert float(table['mean_mm']) > 0


def test_adapt_json_curve_starts_at_zero(capsys):
    code, out, _ = _run(capsys, 'adapt', '--robot', 'paper5', '--deformation', 'tool:0.4',
                        '--mode', 'n2_only', '--samples', '200', '--json', '--test-size', '200')
    assert code == 0
    result = json.loads(out)
    assert DESIGN_KEYS <= set(result)
    curve = result['curve']
    assert curve[0][0] == 0 and curve[-1][0] == 200
    assert curve[-1][1] < curve[0][1] / 5


@pytest.mark.parametrize('argv', [
    ['fit', '--robot', 'no_such_robot', '--grid', '3'],
    ['fit', '--robot', 'paper8', '--grid', 'x'],
    ['fit', '--robot', 'paper8', '--grid', '3,3'],
    ['fit', '--robot', 'paper8', '--grid', '0'],
    ['fit', '--robot', 'paper8', '--grid', '3', '--chains', '0'],
    ['fit', '--robot', 'paper8', '--grid', '3', '--chains', '9'],
    ['fit', '--robot', 'paper8', '--grid', '3', '--split', '4,3'],
    ['fit', '--robot', 'paper8', '--grid', '3', '--learner', 'lstm'],
    ['fit', '--robot', 'paper8', '--grid', '3', '--noise-position-mm', '-1'],
    ['fit', '--robot', 'paper8'],
    ['adapt', '--robot', 'paper5', '--deformation', 'bend:3', '--mode', 'n2_only',
     '--samples', '10'],
    ['adapt', '--robot', 'paper5', '--deformation', 'tool:0.4', '--mode', 'frozen',
     '--samples', '10'],
    ['adapt', '--robot', 'paper5', '--deformation', 'tool:x', '--mode', 'n2_only',
     '--samples', '10'],
    ['adapt', '--robot', 'paper5', '--deformation', 'tool:0.4', '--mode', 'n2_only',
     '--samples', '-3'],
    ['adapt', '--robot', 'paper5', '--deformation', 'tool:0.4', '--mode', 'n2_only',
     '--samples', '10', '--stamp-error-ms', '4'],
    ['adapt', '--robot', 'paper5', '--deformation', 'tool:0.4', '--mode', 'n2_only',
     '--samples', '10', '--motion', 'trajectory', '--stamp-error-ms', 'nan'],
    ['frobnicate'],
    [],
])
def test_bad_arguments_give_one_line_and_exit_2(capsys, argv):
    code, out, err = _run(capsys, *argv)
    assert code == 2
    assert out == ''
    assert len(err.strip().splitlines()) == 1 and err.startswith('kdecomp')


def test_bad_robot_file_names_the_field(capsys, tmp_path):
    bad = tmp_path / 'robot.yaml'
    bad.write_text('name: r\njoints:\n  - {name: j1, a: 0.2, alpha: 1.5, d: 0, theta: 0,'
                   ' lower: 1, upper: -1}\n')
    code, _, err = _run(capsys, 'fit', '--robot', str(bad), '--grid', '3')
    assert code == 2 and 'joints[0].lower' in err and len(err.strip().splitlines()) == 1


def test_module_entry_point_exit_status():
    proc = subprocess.run([sys.executable, '-m', 'kdecomp_ros.cli.main', 'fit', '--robot', 'x'],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and 'Traceback' not in proc.stderr
