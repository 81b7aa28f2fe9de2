"""
Serial chains read from a URDF: exactly the joints from base_link to tip_link.

The URDF is parsed by urdf_parser_py (urdfdom-py), the ROS parser; this module only walks the
kinematic tree.  Revolute, continuous and prismatic joints become the chain's joints, fixed
joints are folded into the next joint's origin (or into the end transform after the last
joint), and every other branch of the tree (fingers, sensors, a mobile base) is ignored.
A joint moves about (or along) its unit axis, after its origin xyz/rpy, as in urdfdom.

The joint ranges are the URDF limits unless a calibration workspace narrows them
(`with_workspace`); a continuous joint has no limits, so its range must come from a workspace.
"""

from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Optional, Sequence

import numpy as np
from scipy.spatial.transform import Rotation
from urdf_parser_py import urdf as urdf_parser
from urdf_parser_py.xml_reflection import core as xml_reflection

from .chain import SerialChain
from .robot import RobotFileError

__all__ = ['MOVABLE_TYPES', 'UrdfChain', 'UrdfJoint', 'chain_from_urdf', 'is_xacro']

MOVABLE_TYPES = ('revolute', 'continuous', 'prismatic')


@dataclass(frozen=True)
class UrdfJoint:
    """
    One movable URDF joint of the chain.

    `origin` is the fixed transform from the previous joint's frame to this joint's frame
    (the fixed joints in between folded in); `lower`/`upper` are the calibration workspace,
    `limit_lower`/`limit_upper` the URDF limits (infinite for a continuous joint),
    `velocity` the URDF velocity limit (rad/s or m/s; infinite when not stated: absent or 0),
    `offset` an encoder offset: at the reported value q the joint stands at q + offset.
    """

    name: str
    kind: str
    origin: np.ndarray
    axis: np.ndarray
    limit_lower: float
    limit_upper: float
    lower: float
    upper: float
    velocity: float = np.inf
    offset: float = 0.0


@dataclass(frozen=True)
class UrdfChain(SerialChain):
    """The chain base_link -> tip_link of a URDF, plus a tool translation in the tip frame."""

    name: str
    joints: tuple
    end: np.ndarray
    base_link: str
    tip_link: str
    description: str
    tool: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def link_transforms(self, q: np.ndarray) -> np.ndarray:
        """Return origin_i @ motion_i(q_i + offset_i) for every joint, shape (N, n, 4, 4)."""
        out = np.empty(q.shape + (4, 4))
        for i, joint in enumerate(self.joints):
            out[:, i] = joint.origin @ _motion(joint.kind, joint.axis, q[:, i] + joint.offset)
        return out

    def end_transform(self) -> np.ndarray:
        """Return the fixed transform from the last joint's frame to tip_link."""
        return self.end

    @property
    def unbounded_joints(self) -> list:
        """Return the names of the joints without a finite range (continuous, no workspace)."""
        return [j.name for j in self.joints if not (np.isfinite(j.lower) and np.isfinite(j.upper))]

    @property
    def prismatic_joints(self) -> list:
        """Return the names of the prismatic joints."""
        return [j.name for j in self.joints if j.kind == 'prismatic']

    def with_workspace(self, lower: Sequence[float], upper: Sequence[float]) -> 'UrdfChain':
        """Narrow the joint ranges to a calibration workspace inside the URDF limits."""
        lower = _workspace_values(lower, 'joint_lower', self.n)
        upper = _workspace_values(upper, 'joint_upper', self.n)
        for joint, lo, hi in zip(self.joints, lower, upper):
            if lo >= hi:
                raise RobotFileError(
                    f'workspace of joint {joint.name}: joint_lower {lo} must be below '
                    f'joint_upper {hi}')
            if lo < joint.limit_lower or hi > joint.limit_upper:
                raise RobotFileError(
                    f'workspace of joint {joint.name}: [{lo}, {hi}] is outside the URDF limits '
                    f'[{joint.limit_lower}, {joint.limit_upper}]')
        return replace(self, joints=tuple(replace(j, lower=float(lo), upper=float(hi))
                                          for j, lo, hi in zip(self.joints, lower, upper)))

    def with_encoder_offset(self, offsets) -> 'UrdfChain':
        """Shift the encoders: the pose seen at reported joints q becomes K(q + offsets)."""
        offsets = np.broadcast_to(np.asarray(offsets, dtype=float), (self.n,))
        return replace(self, joints=tuple(replace(j, offset=j.offset + float(o))
                                          for j, o in zip(self.joints, offsets)))

    def with_link_change(self, delta) -> 'UrdfChain':
        """Lengthen link i (joint i to joint i+1, the last to tip_link) by delta_i metres."""
        delta = np.broadcast_to(np.asarray(delta, dtype=float), (self.n,))
        joints = list(self.joints)
        for i in range(1, self.n):
            joints[i] = replace(joints[i], origin=_lengthened(joints[i].origin, delta[i - 1]))
        return replace(self, joints=tuple(joints), end=_lengthened(self.end, delta[-1]))


def is_xacro(text: str) -> bool:
    """Tell whether a description is an unexpanded xacro file (macros or ${...} left)."""
    # Not the xmlns:xacro declaration: expanded URDFs often keep it.
    return '<xacro:' in text or '${' in text


def chain_from_urdf(text: str, base_link: Optional[str] = None, tip_link: Optional[str] = None,
                    source: str = 'robot') -> UrdfChain:
    """
    Build the chain base_link -> tip_link of the URDF `text`; errors name what is wrong.

    base_link defaults to the root link; tip_link to the only leaf below base_link reached
    through movable joints (leaves that only hang off an earlier link of another leaf's chain,
    e.g. a camera on the forearm, do not count).
    """
    if is_xacro(text):
        raise RobotFileError(f'{source}: a xacro file, not a URDF: expand it first '
                             f'(xacro {source} > robot.urdf)')
    model = _parse(text, source)
    parents = _parent_joints(model, source)
    base = base_link or _root(model, parents, source)
    if base not in model.link_map:
        raise RobotFileError(f'{source}: base_link {base!r} is not a link of the URDF')
    tip = tip_link or _default_tip(model, parents, base, source)
    if tip not in model.link_map:
        raise RobotFileError(f'{source}: tip_link {tip!r} is not a link of the URDF')
    path = _path(parents, base, tip, source)
    joints, end = _chain_joints(path, source)
    if not joints:
        raise RobotFileError(f'{source}: no movable joint between {base} and {tip}')
    return UrdfChain(name=model.name or source, joints=tuple(joints), end=end, base_link=base,
                     tip_link=tip, description=text)


@contextmanager
def _quiet_parser():
    """Silence urdf_parser_py's stderr notes about tags it skips (gazebo, transmission)."""
    previous = xml_reflection.on_error
    xml_reflection.on_error = lambda message: None
    try:
        yield
    finally:
        xml_reflection.on_error = previous


def _parse(text: str, source: str):
    try:
        with _quiet_parser():
            # Bytes: lxml refuses a str that carries an XML encoding declaration.
            model = urdf_parser.URDF.from_xml_string(text.encode())
    except Exception as exc:  # lxml and the reflection layer raise many kinds of error
        detail = str(exc).strip().splitlines()
        detail = detail[-1] if detail else type(exc).__name__
        raise RobotFileError(f'{source}: not a valid URDF: {detail}') from None
    if not model.links:
        raise RobotFileError(f'{source}: not a valid URDF: no <link> elements')
    return model


def _parent_joints(model, source: str) -> dict:
    """Map each child link to the joint above it, checking that the joints form a tree."""
    parents = {}
    for joint in model.joints:
        for role, link in (('parent', joint.parent), ('child', joint.child)):
            if link not in model.link_map:
                raise RobotFileError(
                    f'{source}: joint {joint.name}: {role} link {link!r} is not defined')
        if joint.child in parents:
            raise RobotFileError(f'{source}: link {joint.child} has two parent joints '
                                 f'({parents[joint.child].name}, {joint.name})')
        parents[joint.child] = joint
    return parents


def _root(model, parents: dict, source: str) -> str:
    roots = [name for name in model.link_map if name not in parents]
    if len(roots) != 1:
        raise RobotFileError(f'{source}: expected one root link, found {len(roots)}: '
                             f'{", ".join(roots) or "none (a loop)"}')
    return roots[0]


def _path(parents: dict, base: str, tip: str, source: str) -> list:
    """Return the joints from base down to tip, base first."""
    path, link = [], tip
    while link != base:
        # More steps than joints: the walk went round a loop of joints.
        if link not in parents or len(path) > len(parents):
            raise RobotFileError(f'{source}: tip_link {tip} is not below base_link {base}')
        path.append(parents[link])
        link = parents[link].parent
    return path[::-1]


def _default_tip(model, parents: dict, base: str, source: str) -> str:
    has_children = {joint.parent for joint in model.joints}
    movable = {}
    for leaf in model.link_map:
        if leaf in has_children:
            continue
        try:
            path = _path(parents, base, leaf, source)
        except RobotFileError:
            continue  # not below base_link
        names = tuple(j.name for j in path if j.type != 'fixed')
        if names:
            movable[leaf] = names
    tips = sorted(leaf for leaf, names in movable.items()
                  if not any(other[:len(names)] == names and len(other) > len(names)
                             for other in movable.values()))
    if not tips:
        raise RobotFileError(f'{source}: no movable joint below base_link {base}')
    if len(tips) > 1:
        raise RobotFileError(f'{source}: several tip links below {base}: {", ".join(tips)}; '
                             'choose one with tip_link')
    return tips[0]


def _chain_joints(path: list, source: str):
    """Return the movable joints of the path and the fixed transform after the last one."""
    joints, pending = [], np.eye(4)
    for joint in path:
        origin = pending @ _origin(joint, source)
        if joint.type == 'fixed':
            pending = origin
            continue
        if joint.type not in MOVABLE_TYPES:
            raise RobotFileError(
                f'{source}: joint {joint.name} is {joint.type}: only revolute, continuous, '
                'prismatic and fixed joints can be modelled in a serial chain')
        if joint.mimic is not None:
            raise RobotFileError(f'{source}: joint {joint.name} mimics {joint.mimic.joint}: '
                                 'a mimic joint cannot be part of the calibrated chain')
        lower, upper = _limits(joint, source)
        joints.append(UrdfJoint(name=joint.name, kind=joint.type, origin=origin,
                                axis=_axis(joint, source), limit_lower=lower, limit_upper=upper,
                                lower=lower, upper=upper, velocity=_velocity(joint)))
        pending = np.eye(4)
    return joints, pending


def _finite(values, what: str, source: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise RobotFileError(f'{source}: {what}: expected 3 finite numbers, got {values}')
    return array


def _origin(joint, source: str) -> np.ndarray:
    T = np.eye(4)
    if joint.origin is None:
        return T
    if joint.origin.rpy is not None:
        rpy = _finite(joint.origin.rpy, f'joint {joint.name}: origin rpy', source)
        # URDF rpy: fixed-axis roll about x, then pitch about y, then yaw about z.
        T[:3, :3] = Rotation.from_euler('xyz', rpy).as_matrix()
    if joint.origin.xyz is not None:
        T[:3, 3] = _finite(joint.origin.xyz, f'joint {joint.name}: origin xyz', source)
    return T


def _axis(joint, source: str) -> np.ndarray:
    if joint.axis is None:
        return np.array([1.0, 0.0, 0.0])  # the URDF default
    axis = _finite(joint.axis, f'joint {joint.name}: axis', source)
    norm = np.linalg.norm(axis)
    if norm < 1e-9:
        raise RobotFileError(f'{source}: joint {joint.name}: axis must not be zero')
    return axis / norm


def _velocity(joint) -> float:
    """Return the joint's URDF velocity limit; infinite when absent or 0 (not stated)."""
    velocity = getattr(joint.limit, 'velocity', None)
    try:
        velocity = float(velocity)
    except (TypeError, ValueError):
        return np.inf
    return velocity if np.isfinite(velocity) and velocity > 0 else np.inf


def _limits(joint, source: str):
    if joint.type == 'continuous':
        return -np.inf, np.inf
    limit = joint.limit
    if limit is None or limit.lower is None or limit.upper is None:
        raise RobotFileError(f'{source}: joint {joint.name} ({joint.type}) has no <limit> '
                             'lower/upper')
    lower, upper = float(limit.lower), float(limit.upper)
    if not (np.isfinite(lower) and np.isfinite(upper) and lower < upper):
        raise RobotFileError(f'{source}: joint {joint.name}: limit lower {lower} must be below '
                             f'upper {upper}')
    return lower, upper


def _motion(kind: str, axis: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Return the joint motion transforms for values q (N,): a rotation or a translation."""
    out = np.broadcast_to(np.eye(4), q.shape + (4, 4)).copy()
    if kind == 'prismatic':
        out[:, :3, 3] = q[:, None] * axis
        return out
    # Rodrigues: R = I + sin(q) K + (1 - cos(q)) K^2, K the cross-product matrix of the axis.
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    out[:, :3, :3] += np.sin(q)[:, None, None] * K + (1 - np.cos(q))[:, None, None] * (K @ K)
    return out


def _lengthened(T: np.ndarray, delta: float) -> np.ndarray:
    """Return T with its translation made `delta` metres longer (unchanged if it is zero)."""
    length = np.linalg.norm(T[:3, 3])
    if length == 0.0:
        return T
    out = T.copy()
    out[:3, 3] *= (length + delta) / length
    return out


def _workspace_values(values, what: str, n: int) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.shape != (n,) or not np.all(np.isfinite(array)):
        raise RobotFileError(f'{what}: expected {n} finite values (one per chain joint), '
                             f'got {list(np.atleast_1d(array))}')
    return array
