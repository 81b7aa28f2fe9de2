"""`kdecomp fit/adapt --robot X.urdf [--base-link B] [--tip-link L]` and its one-line errors."""

import json
import math
import re

from kdecomp_ros.cli.main import main
import pytest

from urdf_helpers import ARM, WORKSPACE


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _workspace(lower, upper) -> list:
    """Return the workspace options (with '=': a value list may start with a minus sign)."""
    return [f'--joint-lower={",".join(map(repr, map(float, lower)))}',
            f'--joint-upper={",".join(map(repr, map(float, upper)))}']


def test_urdf_preset_learns_like_its_dh_preset(capsys):
    # Same FK up to a base rotation, same workspace (+-pi): the same learning, the same errors.
    code, out, err = _run(capsys, 'fit', '--robot', 'ur5_urdf', '--grid', '3', '--test-size',
                          '200', '--json', *_workspace([-math.pi] * 6, [math.pi] * 6))
    assert code == 0 and err == ''
    urdf = json.loads(out)
    code, out, _ = _run(capsys, 'fit', '--robot', 'ur5', '--grid', '3', '--test-size', '200',
                        '--json')
    dh = json.loads(out)
    assert urdf['robot'] == 'ur5_urdf' and urdf['samples'] == dh['samples'] == 54
    assert urdf['mean_mm'] == pytest.approx(dh['mean_mm'], rel=1e-9)


def test_urdf_file_with_fingers_base_and_tip_links(capsys, tmp_path):
    path = tmp_path / 'arm.urdf'
    path.write_text(ARM)
    code, out, err = _run(capsys, 'fit', '--robot', str(path), '--base-link', 'base',
                          '--tip-link', 'tcp', *_workspace(*WORKSPACE), '--grid', '5',
                          '--split', '2,3', '--test-size', '200', '--json')
    assert code == 0, err
    result = json.loads(out)
    assert result['split'] == [2, 3] and result['samples'] == 5 ** 2 + 5 ** 3
    # PSOM learns the prismatic and continuous joints too (measured 7.8 mm; grid 3: 120 mm).
    assert result['mean_mm'] < 20


def test_adapt_on_a_urdf_preset(capsys):
    code, out, err = _run(capsys, 'adapt', '--robot', 'iiwa14_urdf', '--learner', 'trig',
                          '--grid', '3', '--deformation', 'tool:0.1', '--mode', 'n2_only',
                          '--samples', '100', '--test-size', '100', '--json')
    assert code == 0, err
    curve = json.loads(out)['curve']
    assert curve[-1][1] < curve[0][1] / 2  # the tool is being learned online


@pytest.mark.parametrize('extra, match', [
    (['--learner', 'dh'], 'learner dh calibrates DH parameters'),
    (['--learner', 'trig'], 'learner trig learns revolute joints only, and j3 is prismatic'),
    (['--tip-link', 'thumb'], "tip_link 'thumb' is not a link"),
    ([], 'several tip links below world: finger_l, finger_r'),
    (['--tip-link', 'tcp', '--joint-lower', '0'], 'give both --joint-lower and --joint-upper'),
    (['--tip-link', 'tcp', *_workspace([0, 0, 0.01, 0, 0], [1, 1, 0.1, 1, 9])],
     r'workspace of joint j5: \[0.0, 9.0\] is outside the URDF limits'),
])
def test_bad_urdf_use_is_one_line_exit_2(capsys, tmp_path, extra, match):
    path = tmp_path / 'arm.urdf'
    path.write_text(ARM)
    if '--learner' in extra:
        extra = extra + ['--tip-link', 'tcp', *_workspace(*WORKSPACE)]
    code, out, err = _run(capsys, 'fit', '--robot', str(path), '--grid', '3', *extra)
    assert code == 2 and out == ''
    assert len(err.splitlines()) == 1
    assert err.startswith('kdecomp: error: ')
    assert re.search(match, err)


@pytest.mark.parametrize('name, text, extra, match', [
    ('arm.urdf.xacro', '<robot name="a"><xacro:include filename="arm.xacro"/></robot>', [],
     'a xacro file, not a URDF: expand it first'),
    ('arm.urdf', ARM[:200], [], 'not a valid URDF'),
    ('arm.urdf', ARM.replace('type="revolute"', 'type="planar"', 1), ['--tip-link', 'tcp'],
     'joint j1 is planar: only revolute, continuous, prismatic and fixed'),
    ('arm.urdf', ARM, ['--tip-link', 'tcp'], r'continuous joint\(s\) j4 have no limits'),
])
def test_bad_descriptions_are_one_line_exit_2(capsys, tmp_path, name, text, extra, match):
    path = tmp_path / name
    path.write_text(text)
    code, out, err = _run(capsys, 'fit', '--robot', str(path), '--grid', '3', *extra)
    assert code == 2 and out == ''
    assert len(err.splitlines()) == 1
    assert re.search(match, err)


def test_chain_options_on_a_dh_robot_are_one_line_exit_2(capsys):
    for extra in (['--tip-link', 'tcp'], ['--joint-lower', '0', '--joint-upper', '1']):
        code, _, err = _run(capsys, 'fit', '--robot', 'paper5', '--grid', '3', *extra)
        assert code == 2 and len(err.splitlines()) == 1
        assert 'apply to URDF robots only' in err
