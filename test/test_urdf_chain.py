"""URDF chains: FK against Pinocchio (an independent URDF FK), presets, deformations, errors."""

from kdecomp_ros.core.robot import load_robot, preset_names, RobotFileError
from kdecomp_ros.core.urdf_chain import chain_from_urdf
import numpy as np
import pytest

from urdf_helpers import ARM, example_robot_data, pinocchio_fk


def _assert_matches_pinocchio(text, chain, count=200, seed=0):
    rng = np.random.default_rng(seed)
    q = chain.random_configurations(count, rng)
    expected = pinocchio_fk(text, chain.base_link, chain.tip_link, chain.joint_names, q, rng)
    assert np.abs(chain.fk(q) - expected).max() < 1e-9


@pytest.mark.parametrize('base, tip, joints', [
    (None, 'tcp', ['j1', 'j2', 'j3', 'j4', 'j5']),
    ('base', 'hand', ['j1', 'j2', 'j3', 'j4', 'j5']),
    ('link_b', 'finger_r', ['j3', 'j4', 'j5', 'finger_r_joint']),
    (None, 'camera', ['j1']),
])
def test_chain_with_fingers_and_fixed_joints_matches_pinocchio(base, tip, joints):
    chain = chain_from_urdf(ARM, base, tip)
    assert chain.joint_names == joints
    assert chain.base_link == (base or 'world') and chain.tip_link == tip
    bounded = [-3.0 if j == 'j4' else lo for j, lo in zip(joints, chain.lower)]
    chain = chain.with_workspace(bounded, [3.0 if j == 'j4' else hi
                                           for j, hi in zip(joints, chain.upper)])
    _assert_matches_pinocchio(ARM, chain)


@pytest.mark.parametrize('relative, tip, n', [
    ('ur_description/urdf/ur5_robot.urdf', 'tool0', 6),
    ('panda_description/urdf/panda.urdf', 'panda_hand', 7),
    ('panda_description/urdf/panda.urdf', 'panda_leftfinger', 8),
])
def test_real_urdfs_match_pinocchio(relative, tip, n):
    text = example_robot_data(relative)
    chain = chain_from_urdf(text, tip_link=tip, source=relative)
    assert chain.n == n
    _assert_matches_pinocchio(text, chain)


@pytest.mark.parametrize('name', ['ur5_urdf', 'iiwa14_urdf', 'panda'])
def test_presets_match_pinocchio(name):
    chain = load_robot(name)
    assert name in preset_names()
    _assert_matches_pinocchio(chain.description, chain)


def _rz(angle):
    T = np.eye(4)
    T[:2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
    return T


@pytest.mark.parametrize('urdf_name, dh_name, base', [
    ('ur5_urdf', 'ur5', _rz(np.pi)),         # base_link is turned by pi against DH frame 0
    ('iiwa14_urdf', 'iiwa14', np.eye(4)),    # same frames, as the preset states
])
def test_urdf_presets_agree_with_their_dh_presets(urdf_name, dh_name, base):
    urdf, dh = load_robot(urdf_name), load_robot(dh_name)
    assert urdf.joint_names == dh.joint_names
    # Offsets 0 and signs +1 on every joint, tool transform identity (stated in the presets).
    q = dh.random_configurations(500, np.random.default_rng(3))
    assert np.abs(urdf.fk(q) - base @ dh.fk(q)).max() < 1e-9


def test_panda_preset_is_example_robot_data_panda_up_to_the_hand():
    ours = load_robot('panda')
    reference = chain_from_urdf(example_robot_data('panda_description/urdf/panda.urdf'),
                                tip_link='panda_hand')
    mine = chain_from_urdf(ours.description, tip_link='panda_hand')
    assert mine.joint_names == reference.joint_names == ours.joint_names
    assert np.allclose(mine.lower, reference.lower) and np.allclose(mine.upper, reference.upper)
    q = mine.random_configurations(200, np.random.default_rng(4))
    assert np.abs(mine.fk(q) - reference.fk(q)).max() < 1e-12


def test_default_tip_and_ambiguous_tips():
    ur5 = load_robot('ur5_urdf')
    assert (ur5.base_link, ur5.tip_link) == ('base_link', 'tool0')
    # The fingers are both tips below the hand; the TCP and the camera only hang off links
    # of the fingers' chains, so they are no candidates.
    with pytest.raises(RobotFileError, match='several tip links below world: finger_l, finger_r'):
        chain_from_urdf(ARM)
    assert chain_from_urdf(ARM, base_link='link_d', tip_link='tcp').joint_names == ['j5']


def test_deformations():
    chain = load_robot('iiwa14_urdf')
    q = chain.random_configurations(30, np.random.default_rng(5))
    T = chain.fk(q)
    tool = chain.with_tool([0.0, 0.0, 0.2]).fk(q)
    assert np.allclose(tool[:, :3, 3], T[:, :3, 3] + 0.2 * T[:, :3, 2])
    offset = np.radians(np.arange(1, 8))
    assert np.allclose(chain.with_encoder_offset(offset).fk(q), chain.fk(q + offset))
    # Lengthening the last link (joint 7 to the flange, 0.126 m) moves the tip along z_7.
    longer = chain.with_link_change(np.r_[np.zeros(6), 0.01]).fk(q)
    assert np.allclose(longer[:, :3, 3], T[:, :3, 3] + 0.01 * T[:, :3, 2])
    assert np.allclose(chain.fk(q), T)  # the original is untouched


def test_workspace_must_lie_inside_the_limits():
    chain = load_robot('panda')
    middle, half = (chain.lower + chain.upper) / 2, (chain.upper - chain.lower) / 4
    narrow = chain.with_workspace(middle - half, middle + half)
    assert np.allclose(narrow.lower, middle - half) and np.allclose(narrow.upper, middle + half)
    assert np.all(narrow.random_configurations(100, np.random.default_rng(0)) >= narrow.lower)
    too_wide = chain.upper.copy()
    too_wide[3] = 0.5  # panda_joint4 stops at -0.0698
    with pytest.raises(RobotFileError, match='panda_joint4.*outside the URDF limits'):
        chain.with_workspace(chain.lower, too_wide)
    with pytest.raises(RobotFileError, match='expected 7 finite values'):
        chain.with_workspace(chain.lower[:3], chain.upper[:3])


def _replace(old, new, text=ARM):
    assert old in text
    return text.replace(old, new)


@pytest.mark.parametrize('text, tip, match', [
    (ARM[:-20], 'tcp', 'not a valid URDF'),
    ('<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:arm/></robot>', None,
     'a xacro file, not a URDF: expand it first'),
    (_replace('name="j2" type="revolute"', 'name="j2" type="floating"'), 'tcp',
     'joint j2 is floating: only revolute, continuous, prismatic and fixed'),
    (_replace('name="j3" type="prismatic"', 'name="j3" type="planar"'), 'tcp',
     'joint j3 is planar'),
    (ARM, 'thumb', "tip_link 'thumb' is not a link"),
    (_replace('<limit lower="-1.5" upper="1.5" effort="1" velocity="1"/>', ''), 'tcp',
     r'joint j2 \(revolute\) has no <limit>'),
    (_replace('lower="-1.5" upper="1.5"', 'lower="1.5" upper="-1.5"'), 'tcp',
     'joint j2: limit lower 1.5 must be below upper -1.5'),
    (_replace('<axis xyz="1 2 2"/>', '<axis xyz="0 0 0"/>'), 'tcp', 'axis must not be zero'),
    (_replace('<child link="link_a"/>', '<child link="link_x"/>'), 'tcp',
     "child link 'link_x' is not defined"),
    (_replace('<axis xyz="0 -1 0"/>', '<axis xyz="0 -1 0"/><mimic joint="j1"/>'), 'tcp',
     'joint j4 mimics j1'),
])
def test_bad_descriptions_give_one_clear_line(text, tip, match):
    with pytest.raises(RobotFileError, match=match) as error:
        chain_from_urdf(text, tip_link=tip, source='arm.urdf')
    assert '\n' not in str(error.value) and str(error.value).startswith('arm.urdf: ')


def test_tip_must_be_below_base():
    with pytest.raises(RobotFileError, match='tip_link link_a is not below base_link link_c'):
        chain_from_urdf(ARM, 'link_c', 'link_a')
    loop = _replace('<joint name="mount" type="fixed"><parent link="world"/>',
                    '<joint name="mount" type="fixed"><parent link="link_a"/>')
    with pytest.raises(RobotFileError, match='tip_link tcp is not below base_link world'):
        chain_from_urdf(loop, 'world', 'tcp')
    with pytest.raises(RobotFileError, match='no movable joint between hand and tcp'):
        chain_from_urdf(ARM, 'hand', 'tcp')


def test_load_robot_reads_urdf_files(tmp_path):
    path = tmp_path / 'arm.urdf'
    path.write_text(ARM)
    chain = load_robot(str(path), tip_link='tcp')
    assert chain.n == 5 and chain.unbounded_joints == ['j4']
    with pytest.raises(ValueError, match='j4 have no finite range'):
        chain.random_configurations(1, np.random.default_rng(0))
    xacro = tmp_path / 'arm.urdf.xacro'
    xacro.write_text('<robot name="a"><link name="${prefix}base"/></robot>')
    with pytest.raises(RobotFileError, match='expand it first'):
        load_robot(str(xacro))
    with pytest.raises(RobotFileError, match='apply to URDF robots only'):
        load_robot('paper5', tip_link='tool0')
