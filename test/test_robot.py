"""Robot models: DH forward kinematics, presets, deformations, YAML validation."""

from kdecomp_ros.core.robot import load_robot, preset_names, robot_from_dict, RobotFileError
import numpy as np
import pytest
import yaml


def test_presets_are_available():
    names = preset_names()
    for required in ('paper5', 'paper8', 'paper12', 'paper8_gmm'):
        assert required in names
    # At least two real arms from published DH tables.
    assert {'ur5', 'puma560'} <= set(names)


@pytest.mark.parametrize('name, n, reach', [
    ('paper5', 5, 1.0), ('paper8', 8, 1.6), ('paper12', 12, 2.4), ('paper8_gmm', 8, 0.8)])
def test_paper_robots_at_rest(name, n, reach):
    robot = load_robot(name)
    assert robot.n == n
    T = robot.fk(np.zeros(n))
    assert np.allclose(T[:3, 3], [reach, 0, 0])


def test_fk_matches_explicit_dh_product():
    robot = load_robot('puma560')
    q = robot.random_configurations(7, np.random.default_rng(0))

    def dh(a, alpha, d, theta):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                         [0, sa, ca, d], [0, 0, 0, 1]])

    batch = robot.fk(q)
    for i, qi in enumerate(q):
        T = np.eye(4)
        for j, joint in enumerate(robot.joints):
            T = T @ dh(joint.a, joint.alpha, joint.d, joint.theta + qi[j])
        assert np.allclose(batch[i], T, atol=1e-12)


def test_deformations():
    robot = load_robot('paper5')
    q = robot.random_configurations(20, np.random.default_rng(1))
    T = robot.fk(q)
    tool = robot.with_tool([0.4, 0, 0]).fk(q)
    assert np.allclose(tool[:, :3, 3], T[:, :3, 3] + 0.4 * T[:, :3, 0])
    shifted = robot.with_encoder_offset(np.radians(10)).fk(q)
    assert np.allclose(shifted, robot.fk(q + np.radians(10)))
    longer = robot.with_link_change(0.01)
    assert all(j.a == pytest.approx(0.21) for j in longer.joints)
    assert not np.allclose(longer.fk(q), T)
    # The original robot is untouched.
    assert np.allclose(robot.fk(q), T)


def _valid():
    return {'name': 'r', 'joints': [
        {'name': 'j1', 'a': 0.2, 'alpha': 1.57, 'd': 0.0, 'theta': 0.0, 'lower': -1, 'upper': 1},
        {'name': 'j2', 'a': 0.2, 'alpha': 1.57, 'd': 0.0, 'theta': 0.0, 'lower': -1, 'upper': 1},
    ], 'tool': [0, 0, 0]}


@pytest.mark.parametrize('mutate, field', [
    (lambda d: d['joints'][1].pop('alpha'), 'joints[1].alpha'),
    (lambda d: d['joints'][0].update(a='long'), 'joints[0].a'),
    (lambda d: d['joints'][0].update(d=float('nan')), 'joints[0].d'),
    (lambda d: d['joints'][0].update(upper=float('inf')), 'joints[0].upper'),
    (lambda d: d['joints'][1].update(lower=1.0), 'joints[1].lower'),
    (lambda d: d['joints'][1].update(lower=2.0), 'joints[1].lower'),
    (lambda d: d.update(joints=[]), 'joints'),
    (lambda d: d.update(tool=[0, 0]), 'tool'),
    (lambda d: d['joints'][1].update(name='j1'), 'duplicate'),
    (lambda d: d['joints'][0].update(extra=1), 'joints[0].extra'),
    (lambda d: d['joints'][0].update(theta=True), 'joints[0].theta'),
])
def test_bad_robot_descriptions_name_the_field(mutate, field):
    data = _valid()
    mutate(data)
    with pytest.raises(RobotFileError, match=field.replace('[', r'\[').replace(']', r'\]')):
        robot_from_dict(data)


def test_load_robot_file_errors(tmp_path):
    good = tmp_path / 'good.yaml'
    good.write_text(yaml.safe_dump(_valid()))
    assert load_robot(str(good)).n == 2
    bad = tmp_path / 'bad.yaml'
    bad.write_text('joints: [unclosed')
    with pytest.raises(RobotFileError, match='not valid YAML'):
        load_robot(str(bad))
    with pytest.raises(RobotFileError, match='cannot read'):
        load_robot(str(tmp_path / 'missing.yaml'))
    with pytest.raises(RobotFileError, match='unknown robot'):
        load_robot('no_such_preset')
