"""The calibration chain from a robot description: joint names, workspace, learner checks."""

from kdecomp_ros.calibration.description import calibration_chain, DescriptionGate
from kdecomp_ros.core.robot import load_robot, RobotFileError
import numpy as np
import pytest

from urdf_helpers import ARM, WORKSPACE


def _urdf(name: str) -> str:
    return load_robot(name).description


def test_defaults_come_from_the_description():
    chain = calibration_chain(_urdf('ur5_urdf'))
    assert chain.joint_names == load_robot('ur5').joint_names
    assert chain.chain.tip_link == 'tool0'
    assert np.allclose(chain.upper, [2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi])
    assert np.allclose(chain.lower, -chain.upper)


def test_workspace_and_joint_names_are_checked_and_kept():
    lower, upper = [-1.0, -0.5, -1.0, -1.5, -1.0, 0.0, -1.0], [1.0, 0.5, 1.0, -0.5, 1.0, 2.0, 1.0]
    names = [f'panda_joint{i}' for i in range(1, 8)]
    chain = calibration_chain(_urdf('panda'), 'panda_link0', 'panda_hand_tcp', names, lower,
                              upper, learner='trig')
    assert chain.joint_names == names
    assert np.allclose(chain.lower, lower) and np.allclose(chain.upper, upper)
    q = chain.chain.random_configurations(50, np.random.default_rng(0))
    assert np.all((q >= lower) & (q <= upper))


def test_continuous_joints_need_a_workspace():
    with pytest.raises(RobotFileError, match=r'continuous joint\(s\) j4 have no limits: give a '
                                             'calibration workspace'):
        calibration_chain(ARM, tip_link='tcp')
    chain = calibration_chain(ARM, tip_link='tcp', lower=WORKSPACE[0], upper=WORKSPACE[1])
    assert chain.lower[3] == -3.0 and chain.upper[3] == 3.0


@pytest.mark.parametrize('kwargs, match', [
    ({'joint_names': ['j1', 'j2', 'j3', 'j5', 'j4']}, 'are not the joints of the chain'),
    ({'lower': WORKSPACE[0]}, 'give both joint_lower and joint_upper'),
    ({'upper': [2.6, 1.2, 0.18, 3.0, 2.5]}, 'give both'),
    ({'lower': WORKSPACE[0], 'upper': [2.6, 1.2, 0.18, 3.0, 2.5]},
     r'workspace of joint j1: \[-2.0, 2.6\] is outside the URDF limits \[-2.5, 2.5\]'),
    ({'lower': WORKSPACE[0], 'upper': WORKSPACE[1], 'learner': 'trig'},
     'learner trig learns revolute joints only, and j3 is prismatic: use psom or gmm'),
    ({'lower': WORKSPACE[0], 'upper': WORKSPACE[1], 'learner': 'dh'},
     'learner dh calibrates DH parameters'),
    ({'tip_link': ''}, 'several tip links below world: finger_l, finger_r'),
    ({'base_link': 'palm'}, "base_link 'palm' is not a link"),
])
def test_bad_parameters_give_one_clear_line(kwargs, match):
    kwargs = {'tip_link': 'tcp', **kwargs}
    with pytest.raises(RobotFileError, match=match) as error:
        calibration_chain(ARM, **kwargs)
    assert '\n' not in str(error.value)


def test_learners_that_can_learn_prismatic_joints_are_accepted():
    for learner in ('psom', 'gmm'):
        chain = calibration_chain(ARM, tip_link='tcp', lower=WORKSPACE[0], upper=WORKSPACE[1],
                                  learner=learner)
        assert chain.chain.prismatic_joints == ['j3']


def test_the_evaluator_checks_no_learner():
    # learner None (the evaluator learns nothing): a chain no learner would refuse is fine.
    chain = calibration_chain(_urdf('panda'), learner=None)
    assert chain.chain.tip_link == 'panda_hand_tcp'
    with pytest.raises(RobotFileError, match='learner dh'):
        calibration_chain(_urdf('panda'), learner='dh')


def test_the_first_description_decides_and_a_different_one_is_refused():
    warnings = []
    gate = DescriptionGate(tip_link='tcp', lower=WORKSPACE[0], upper=WORKSPACE[1],
                           warn=warnings.append)
    chain = gate.offer(ARM, '/robot_description')
    assert chain.joint_names == ['j1', 'j2', 'j3', 'j4', 'j5']
    assert gate.offer(ARM, '/robot_description') is None and not warnings   # a repeat
    assert gate.offer(_urdf('panda'), '/robot_description') is None
    assert gate.offer('not even xml', '/robot_description') is None        # not parsed
    assert gate.refused == 2 and len(warnings) == 2
    assert 'a different robot description, refused' in warnings[0]
    assert 'restart the node to change robots' in warnings[0]


def test_a_bad_first_description_raises_and_decides_nothing():
    gate = DescriptionGate(learner='trig')
    with pytest.raises(RobotFileError, match='not a valid URDF'):
        gate.offer('<robot name="x"><link name="a"></robot>', 'parameter robot_description')
    assert gate.text is None
    assert gate.offer(_urdf('ur5_urdf'), '/robot_description').joint_names[0] == \
        'shoulder_pan_joint'


def test_the_description_velocity_limits_cap_the_joint_speed_check():
    ur5 = calibration_chain(_urdf('ur5_urdf'))       # velocity 3.15 (arm) and 3.2 (wrist)
    limits = [6.3, 6.3, 6.3, 6.4, 6.4, 6.4]
    assert ur5.joint_speeds([10.0]) == pytest.approx(limits)
    assert ur5.joint_speeds([1.0, 20.0, 1.0, 1.0, 1.0, 1.0]) == pytest.approx(
        [1.0, 6.3, 1.0, 1.0, 1.0, 1.0])
    assert ur5.joint_params({'max_joint_speed': [10.0]})['max_joint_speed'] == \
        pytest.approx(limits)
    # A continuous joint without <limit>, and DH descriptions (velocity 0: not stated).
    arm = calibration_chain(ARM, tip_link='tcp', lower=WORKSPACE[0], upper=WORKSPACE[1])
    assert arm.joint_speeds([10.0]) == pytest.approx([2.0, 2.0, 2.0, 10.0, 2.0])
    assert calibration_chain(_urdf('paper5')).joint_speeds([10.0]) == [10.0] * 5
    # A wrong count stays as given, for the pairing's check to name.
    assert ur5.joint_speeds([1.0, 2.0]) == [1.0, 2.0]
