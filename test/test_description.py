"""The calibration chain from a robot description: joint names, workspace, learner checks."""

from kdecomp_ros.calibration.description import calibration_chain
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
