"""
The URDF of a DH robot: the same chain, written as robot_state_publisher would publish it.

sim_arm publishes its robot on `robot_description`, and the learner and evaluator take the
joints from there, whatever the robot file was: a DH robot is published as this URDF.  Each
DH joint becomes a revolute joint about its z axis whose origin is the previous joint's
Tz(d) Tx(a) Rx(alpha) followed by Rz(theta); the last joint's Tz(d) Tx(a) Rx(alpha) and the
tool translation are a fixed joint to the tip link `tool`.  The product is exactly the DH
forward kinematics Rz(theta + q) Tz(d) Tx(a) Rx(alpha) ... (to rounding: the numbers are
written with 17 significant digits).
"""

from typing import Tuple
import warnings
import xml.etree.ElementTree as ElementTree

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ['BASE_LINK', 'TIP_LINK', 'dh_urdf']

BASE_LINK = 'base'
TIP_LINK = 'tool'


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _link_transform(a: float, alpha: float, d: float) -> np.ndarray:
    """Return Tz(d) Tx(a) Rx(alpha): the part of a DH transform after the joint rotation."""
    T = np.eye(4)
    T[:3, :3] = _rot_x(alpha)
    T[:3, 3] = [a, 0.0, d]
    return T


def _xyz_rpy(T: np.ndarray) -> Tuple[str, str]:
    """Return a transform as URDF origin attributes xyz and rpy (fixed axes x, y, z)."""
    with warnings.catch_warnings():
        # At pitch +-90 deg scipy warns that roll and yaw are not unique; the angles it
        # returns still give the same rotation, which is all a URDF origin needs.
        warnings.simplefilter('ignore', UserWarning)
        rpy = Rotation.from_matrix(T[:3, :3]).as_euler('xyz')
    return ' '.join(repr(float(v)) for v in T[:3, 3]), ' '.join(repr(float(v)) for v in rpy)


def _joint(robot_xml: ElementTree.Element, name: str, kind: str, parent: str, child: str,
           origin: np.ndarray) -> ElementTree.Element:
    joint = ElementTree.SubElement(robot_xml, 'joint', name=name, type=kind)
    ElementTree.SubElement(joint, 'parent', link=parent)
    ElementTree.SubElement(joint, 'child', link=child)
    xyz, rpy = _xyz_rpy(origin)
    ElementTree.SubElement(joint, 'origin', xyz=xyz, rpy=rpy)
    return joint


def dh_urdf(robot) -> str:
    """
    Return the URDF text of a DH robot (core.robot.Robot): base link `base`, tip `tool`.

    Link i is `link<i>` (after joint i); the joints keep the robot's names and ranges.
    """
    root = ElementTree.Element('robot', name=robot.name)
    links = [BASE_LINK] + [f'link{i}' for i in range(1, robot.n + 1)] + [TIP_LINK]
    for link in links:
        ElementTree.SubElement(root, 'link', name=link)
    before = np.eye(4)                 # Tz(d) Tx(a) Rx(alpha) of the previous joint
    for i, j in enumerate(robot.joints):
        origin = before.copy()
        origin[:3, :3] = origin[:3, :3] @ _rot_z(j.theta)
        joint = _joint(root, j.name, 'revolute', links[i], links[i + 1], origin)
        ElementTree.SubElement(joint, 'axis', xyz='0 0 1')
        # effort and velocity are required by the URDF schema; 0 means not stated.
        ElementTree.SubElement(joint, 'limit', lower=repr(float(j.lower)),
                               upper=repr(float(j.upper)), effort='0', velocity='0')
        before = _link_transform(j.a, j.alpha, j.d)
    end = before.copy()
    end[:3, 3] += end[:3, :3] @ np.asarray(robot.tool, dtype=float)
    tip_joint = f'{TIP_LINK}_joint'
    while tip_joint in robot.joint_names:      # joint names must be unique in a URDF
        tip_joint = f'_{tip_joint}'
    _joint(root, tip_joint, 'fixed', links[-2], TIP_LINK, end)
    ElementTree.indent(root)
    return '<?xml version="1.0"?>\n' + ElementTree.tostring(root, encoding='unicode') + '\n'
