"""
Serial revolute chains in standard Denavit-Hartenberg form, read from the robot YAML.

`load_robot` also reads URDF robots (urdf_chain.py); both kinds share the `SerialChain`
interface (chain.py).

Only the simulator (and the tests) look inside a `Robot`: the learners see joint names and
joint ranges, nothing else.  Deformations (`with_tool`, `with_encoder_offset`,
`with_link_change`) return new robots, so the undeformed model stays available for
comparisons.
"""

from dataclasses import dataclass, field, replace
import math
from pathlib import Path
from typing import Optional

import numpy as np
import yaml

from .chain import SerialChain
from .dh_urdf import dh_urdf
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
class Robot(SerialChain):
    """A serial chain of revolute joints in standard DH form, base to tip, plus a tool."""

    name: str
    joints: tuple
    tool: np.ndarray = field(default_factory=lambda: np.zeros(3))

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

    @property
    def description(self) -> str:
        """Return the robot as URDF text (core.dh_urdf), as sim_arm publishes it."""
        return dh_urdf(self)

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
    """Where the preset robot files live: the source tree, or an installed share/ directory."""
    here = Path(__file__).resolve()
    dirs = [here.parents[2] / 'config' / 'robots']
    # pip and colcon installs put data files under <prefix>/share/kdecomp_ros.
    for parent in here.parents:
        dirs.append(parent / 'share' / 'kdecomp_ros' / 'config' / 'robots')
    return [d for d in dirs if d.is_dir()]


_PRESET_SUFFIXES = ('.yaml', '.urdf')


def preset_names() -> list:
    """Names of the robot presets (DH YAMLs and URDFs) that can be passed instead of a path."""
    return sorted({p.stem for d in _preset_dirs() for suffix in _PRESET_SUFFIXES
                   for p in d.glob(f'*{suffix}')})


def _robot_path(spec: str) -> Path:
    """Return the file of a preset name or a path."""
    path = Path(spec)
    if path.suffix:
        return path
    for d in _preset_dirs():
        for suffix in _PRESET_SUFFIXES:
            if (d / f'{spec}{suffix}').is_file():
                return d / f'{spec}{suffix}'
    raise RobotFileError(
        f'unknown robot {spec!r}: not a file, and presets are {", ".join(preset_names())}')


def load_robot(spec: str, base_link: Optional[str] = None, tip_link: Optional[str] = None):
    """
    Load a robot from a preset name (e.g. 'paper8'), a DH YAML or a URDF file path.

    A URDF gives the chain `base_link` -> `tip_link` (defaults: see
    `urdf_chain.chain_from_urdf`); the two links mean nothing for a DH YAML.
    """
    path = _robot_path(spec)
    try:
        text = path.read_text()
    except OSError as exc:
        raise RobotFileError(f'{spec}: cannot read: {exc.strerror}') from None
    except UnicodeDecodeError as exc:
        raise RobotFileError(f'{spec}: not a text file ({exc.reason} at byte {exc.start})') \
            from None
    if path.suffix in ('.urdf', '.xacro') or text.lstrip().startswith('<'):
        # Imported here: urdf_chain imports RobotFileError from this module.
        from .urdf_chain import chain_from_urdf
        return chain_from_urdf(text, base_link, tip_link, source=str(spec))
    if base_link or tip_link:
        raise RobotFileError(f'{spec}: base_link and tip_link apply to URDF robots only')
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise RobotFileError(f'{spec}: not valid YAML: {str(exc).splitlines()[0]}') from None
    return robot_from_dict(data, source=str(spec))
