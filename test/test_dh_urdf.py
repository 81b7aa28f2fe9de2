"""The URDF of a DH robot (what sim_arm publishes): the same chain, to rounding."""

from kdecomp_ros.core.dh_urdf import BASE_LINK, TIP_LINK
from kdecomp_ros.core.robot import Joint, load_robot, preset_names, Robot
from kdecomp_ros.core.urdf_chain import chain_from_urdf
import numpy as np
import pytest

from urdf_helpers import pinocchio_fk

DH_PRESETS = [name for name in preset_names() if isinstance(load_robot(name), Robot)]
# theta offsets, d and a in every joint, and alpha = theta = 90 deg: the rpy of joint b's
# origin is at pitch 90 deg, where roll and yaw are not unique.
GIMBAL = Robot('gimbal', (
    Joint('a', 0.1, np.pi / 2, 0.2, np.pi / 2, -1.0, 1.0),
    Joint('b', 0.3, -np.pi / 2, 0.05, np.pi / 2, -2.0, 0.5),
    Joint('c', -0.15, 0.3, -0.1, -2.0, -0.5, 3.0)), tool=np.array([0.01, -0.02, 0.1]))


@pytest.mark.parametrize('robot', [load_robot(n).with_tool([0.02, -0.03, 0.11])
                                   for n in DH_PRESETS] + [GIMBAL], ids=DH_PRESETS + ['gimbal'])
def test_dh_urdf_fk_equals_the_dh_fk(robot):
    text = robot.description
    chain = chain_from_urdf(text)                      # the default base and tip
    assert (chain.base_link, chain.tip_link) == (BASE_LINK, TIP_LINK)
    assert chain.joint_names == robot.joint_names
    np.testing.assert_array_equal(chain.lower, robot.lower)
    np.testing.assert_array_equal(chain.upper, robot.upper)
    rng = np.random.default_rng(0)
    q = robot.random_configurations(300, rng)
    assert np.abs(chain.fk(q) - robot.fk(q)).max() < 1e-9
    # And by an independent URDF reader.
    oracle = pinocchio_fk(text, BASE_LINK, TIP_LINK, robot.joint_names, q[:50], rng)
    assert np.abs(oracle - robot.fk(q[:50])).max() < 1e-9


def test_names_that_need_escaping_and_a_joint_called_like_the_tool_joint():
    robot = Robot('a "quoted" <arm> & co', (
        Joint('tool_joint', 0.1, 0.2, 0.3, 0.0, -1.0, 1.0),
        Joint('j&2', 0.2, 0.0, 0.0, 0.1, -1.0, 1.0)))
    chain = chain_from_urdf(robot.description)
    assert chain.name == robot.name and chain.joint_names == robot.joint_names
    q = robot.random_configurations(20, np.random.default_rng(1))
    assert np.abs(chain.fk(q) - robot.fk(q)).max() < 1e-9
