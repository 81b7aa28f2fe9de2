"""
Serial revolute chains in standard Denavit-Hartenberg form, read from the robot YAML.

Only the simulator (and the tests) look inside a `Robot`: the learners see joint names and
joint ranges, nothing else.  Deformations (`with_tool`, `with_encoder_offset`,
`with_link_change`) return new robots, so the undeformed model stays available for
comparisons.
"""

from dataclasses import dataclass, field, replace
import math
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from ..errors import UserInputError

__all__ = ['Joint', 'Robot', 'RobotFileError', 'load_robot', 'preset_names', 'robot_from_dict']


class RobotFileError(UserInputError):
    """A robot description that cannot be used; the message names the offending field."""


@dataclass(frozen=True)
class Joint:
    """One revolute joint: standard DH parameters (SI units) and its range."""

    name: str
    a: float
    alpha: float
    d: float
    theta: float
    lower: float
    upper: float


@dataclass(frozen=True)
class Robot:
    """A serial chain of revolute joints, base to tip, plus a tool translation."""

    name: str
    joints: tuple
    tool: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def n(self) -> int:
        """Return the number of joints."""
        return len(self.joints)

    @property
    def joint_names(self) -> list:
        """Return the joint names, base to tip."""
        return [j.name for j in self.joints]

    @property
    def lower(self) -> np.ndarray:
        """Return the lower joint limits (rad)."""
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        """Return the upper joint limits (rad)."""
        return np.array([j.upper for j in self.joints])

    def fk(self, q) -> np.ndarray:
        """Forward kinematics: q of shape (N, n) or (n,) -> poses (N, 4, 4) or (4, 4)."""
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        q = np.atleast_2d(q)
        if q.shape[1] != self.n:
            raise ValueError(f'expected {self.n} joint values, got {q.shape[1]}')
        T = self.link_transforms(q)
        out = T[:, 0]
        for i in range(1, self.n):
            out = out @ T[:, i]
        out = out.copy()
        out[:, :3, 3] += out[:, :3, :3] @ self.tool
        return out[0] if single else out

    def link_transforms(self, q: np.ndarray) -> np.ndarray:
        """Per-joint DH transforms Rz(theta+q) Tz(d) Tx(a) Rx(alpha), shape (N, n, 4, 4)."""
        a = np.array([j.a for j in self.joints])
        alpha = np.array([j.alpha for j in self.joints])
        d = np.array([j.d for j in self.joints])
        theta = q + np.array([j.theta for j in self.joints])
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = np.cos(alpha), np.sin(alpha)
        T = np.zeros(q.shape + (4, 4))
        T[..., 0, 0] = ct
        T[..., 0, 1] = -st * ca
        T[..., 0, 2] = st * sa
        T[..., 0, 3] = a * ct
        T[..., 1, 0] = st
        T[..., 1, 1] = ct * ca
        T[..., 1, 2] = -ct * sa
        T[..., 1, 3] = a * st
        T[..., 2, 1] = sa
        T[..., 2, 2] = ca
        T[..., 2, 3] = d
        T[..., 3, 3] = 1.0
        return T

    def random_configurations(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform random configurations inside the joint ranges, shape (count, n)."""
        return rng.uniform(self.lower, self.upper, size=(count, self.n))

    def with_tool(self, xyz: Sequence[float]) -> 'Robot':
        """Add a translation of the end effector in the last frame (tool use)."""
        return replace(self, tool=self.tool + np.asarray(xyz, dtype=float))

    def with_encoder_offset(self, offsets) -> 'Robot':
        """Shift the encoders: the pose seen at reported joints q becomes K(q + offsets)."""
        offsets = np.broadcast_to(np.asarray(offsets, dtype=float), (self.n,))
        return replace(self, joints=tuple(
            replace(j, theta=j.theta + float(o)) for j, o in zip(self.joints, offsets)))

    def with_link_change(self, delta_a) -> 'Robot':
        """Change the link lengths a_i by delta_a (metres, scalar or per joint)."""
        delta_a = np.broadcast_to(np.asarray(delta_a, dtype=float), (self.n,))
        return replace(self, joints=tuple(
            replace(j, a=j.a + float(da)) for j, da in zip(self.joints, delta_a)))

    def to_dict(self) -> dict:
        """Return the robot YAML content for this robot."""
        return {
            'name': self.name,
            'joints': [{'name': j.name, 'a': j.a, 'alpha': j.alpha, 'd': j.d, 'theta': j.theta,
                        'lower': j.lower, 'upper': j.upper} for j in self.joints],
            'tool': [float(v) for v in self.tool],
        }


_JOINT_KEYS = ('name', 'a', 'alpha', 'd', 'theta', 'lower', 'upper')


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RobotFileError(f'{where}: expected a number, got {value!r}')
    if not math.isfinite(value):
        raise RobotFileError(f'{where}: must be finite, got {value!r}')
    return float(value)


def robot_from_dict(data, source: str = 'robot') -> Robot:
    """Validate a parsed robot YAML document and build the robot."""
    if not isinstance(data, dict):
        raise RobotFileError(f'{source}: expected a mapping with name and joints')
    name = data.get('name', source)
    if not isinstance(name, str):
        raise RobotFileError(f'{source}: name: expected a string, got {name!r}')
    joints_data = data.get('joints')
    if not isinstance(joints_data, list) or not joints_data:
        raise RobotFileError(f'{source}: joints: expected a non-empty list')
    joints = []
    for i, entry in enumerate(joints_data):
        where = f'{source}: joints[{i}]'
        if not isinstance(entry, dict):
            raise RobotFileError(f'{where}: expected a mapping')
        for key in _JOINT_KEYS:
            if key not in entry:
                raise RobotFileError(f'{where}.{key}: missing')
        unknown = sorted(set(entry) - set(_JOINT_KEYS))
        if unknown:
            raise RobotFileError(f'{where}.{unknown[0]}: unknown key')
        if not isinstance(entry['name'], str) or not entry['name']:
            raise RobotFileError(f'{where}.name: expected a non-empty string')
        values = {k: _number(entry[k], f'{where}.{k}') for k in _JOINT_KEYS[1:]}
        if values['lower'] >= values['upper']:
            raise RobotFileError(f'{where}.lower: must be below upper '
                                 f'({values["lower"]} >= {values["upper"]})')
        joints.append(Joint(name=entry['name'], **values))
    names = [j.name for j in joints]
    if len(set(names)) != len(names):
        raise RobotFileError(f'{source}: joints: duplicate joint names')
    tool = data.get('tool', [0.0, 0.0, 0.0])
    if not isinstance(tool, list) or len(tool) != 3:
        raise RobotFileError(f'{source}: tool: expected a list of 3 numbers')
    tool = np.array([_number(v, f'{source}: tool[{i}]') for i, v in enumerate(tool)])
    unknown = sorted(set(data) - {'name', 'joints', 'tool'})
    if unknown:
        raise RobotFileError(f'{source}: {unknown[0]}: unknown key')
    return Robot(name=name, joints=tuple(joints), tool=tool)


def _preset_dirs() -> list:
    """Where the preset YAMLs live: the source tree, or an installed share/ directory."""
    here = Path(__file__).resolve()
    dirs = [here.parents[2] / 'config' / 'robots']
    # pip and colcon installs put data files under <prefix>/share/kdecomp_ros.
    for parent in here.parents:
        dirs.append(parent / 'share' / 'kdecomp_ros' / 'config' / 'robots')
    return [d for d in dirs if d.is_dir()]


def preset_names() -> list:
    """Names of the robot presets that can be passed instead of a file path."""
    return sorted({p.stem for d in _preset_dirs() for p in d.glob('*.yaml')})


def load_robot(spec: str) -> Robot:
    """Load a robot from a preset name (e.g. 'paper8') or a YAML file path."""
    path = Path(spec)
    if not path.suffix:
        for d in _preset_dirs():
            if (d / f'{spec}.yaml').is_file():
                path = d / f'{spec}.yaml'
                break
        else:
            raise RobotFileError(
                f'unknown robot {spec!r}: not a file, and presets are {", ".join(preset_names())}')
    try:
        text = path.read_text()
    except OSError as exc:
        raise RobotFileError(f'{spec}: cannot read: {exc.strerror}') from None
    except UnicodeDecodeError as exc:
        raise RobotFileError(f'{spec}: not a text file ({exc.reason} at byte {exc.start})') \
            from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise RobotFileError(f'{spec}: not valid YAML: {str(exc).splitlines()[0]}') from None
    return robot_from_dict(data, source=str(spec))
