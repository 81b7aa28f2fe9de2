"""URDF test material: a chain with fingers and fixed joints, real arms' URDFs, Pinocchio FK."""

from importlib import metadata
from pathlib import Path

import numpy as np
import pinocchio

# A chain with a fixed base offset, a non-unit tilted axis, a prismatic and a continuous joint,
# a fixed joint mid-chain, a camera on link_a, two fingers and a fixed TCP on the hand.
ARM = """<?xml version="1.0" encoding="utf-8"?>
<robot name="arm_with_fingers">
  <link name="world"/><link name="base"/><link name="link_a"/><link name="link_b"/>
  <link name="link_b2"/><link name="link_c"/><link name="link_d"/><link name="hand"/>
  <link name="tcp"/><link name="camera"/><link name="finger_l"/><link name="finger_r"/>
  <joint name="mount" type="fixed"><parent link="world"/><child link="base"/>
    <origin xyz="0.1 -0.2 0.05" rpy="0.1 0.2 0.3"/></joint>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link_a"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>
  <joint name="camera_mount" type="fixed"><parent link="link_a"/><child link="camera"/>
    <origin xyz="0.05 0 0.1" rpy="0 1.2 0"/></joint>
  <joint name="j2" type="revolute"><parent link="link_a"/><child link="link_b"/>
    <origin xyz="0.02 0.1 0" rpy="1.5707963267948966 0 0.4"/><axis xyz="1 2 2"/>
    <limit lower="-1.5" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="spacer" type="fixed"><parent link="link_b"/><child link="link_b2"/>
    <origin xyz="0.35 0 0.01" rpy="0 0 -0.2"/></joint>
  <joint name="j3" type="prismatic"><parent link="link_b2"/><child link="link_c"/>
    <origin xyz="0 0 0.05" rpy="0 -0.3 0"/><axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.2" effort="1" velocity="1"/></joint>
  <joint name="j4" type="continuous"><parent link="link_c"/><child link="link_d"/>
    <origin xyz="0.25 0 0" rpy="-1.0 0.5 2.0"/><axis xyz="0 -1 0"/></joint>
  <joint name="j5" type="revolute"><parent link="link_d"/><child link="hand"/>
    <origin xyz="0 0.08 0.02"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="tcp_joint" type="fixed"><parent link="hand"/><child link="tcp"/>
    <origin xyz="0 0 0.12" rpy="0 0 0.7853981633974483"/></joint>
  <joint name="finger_l_joint" type="prismatic"><parent link="hand"/><child link="finger_l"/>
    <origin xyz="0 0 0.06"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="1" velocity="1"/></joint>
  <joint name="finger_r_joint" type="prismatic"><parent link="hand"/><child link="finger_r"/>
    <origin xyz="0 0 0.06"/><axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" effort="1" velocity="1"/></joint>
</robot>
"""
# A calibration workspace for ARM's chain world -> tcp (j1, j2, j3, j4, j5; j4 is continuous).
WORKSPACE = ([-2.0, -1.0, 0.02, -3.0, -2.5], [2.0, 1.2, 0.18, 3.0, 2.5])


def example_robot_data(relative: str) -> str:
    """Return the text of a URDF shipped by the example-robot-data wheel."""
    root = metadata.distribution('example-robot-data').locate_file(
        'cmeel.prefix/share/example-robot-data/robots')
    return (Path(root) / relative).read_text()


def pinocchio_fk(text: str, base: str, tip: str, names, q, rng) -> np.ndarray:
    """FK of base -> tip by Pinocchio; joints outside `names` (fingers) get random values."""
    model = pinocchio.buildModelFromXML(text)
    data = model.createData()
    base_id, tip_id = model.getFrameId(base), model.getFrameId(tip)
    out = []
    for qi in q:
        config = pinocchio.neutral(model)
        for j in range(1, model.njoints):
            name, joint = model.names[j], model.joints[j]
            value = qi[names.index(name)] if name in names else rng.uniform(0.0, 0.04)
            if joint.nq == 2:  # a continuous joint: (cos, sin)
                config[joint.idx_q:joint.idx_q + 2] = np.cos(value), np.sin(value)
            else:
                config[joint.idx_q] = value
        pinocchio.framesForwardKinematics(model, data, config)
        out.append((data.oMf[base_id].inverse() * data.oMf[tip_id]).homogeneous)
    return np.array(out)
