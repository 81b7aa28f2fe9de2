"""
From a robot description (URDF text) to the joints a learner or evaluator calibrates.

The nodes get the URDF from `robot_description` (or a parameter) together with base_link,
tip_link and optional joint_names / joint_lower / joint_upper; this module turns them into the
chain's joint names and ranges, or one clear error.  joint_lower/joint_upper are a calibration
workspace: the offline phase and the test set stay inside it, so it must lie inside the URDF
limits, and a continuous joint (no limits) needs one.

The first description a node takes decides its robot for good (`DescriptionGate`): the model,
the offline phase and the test set are all built for those joints, so a different
description published later is refused (restart the node to change robots).
"""

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np

from ..core.robot import RobotFileError
from ..core.urdf_chain import chain_from_urdf, UrdfChain

__all__ = ['CalibrationChain', 'DescriptionGate', 'calibration_chain', 'check_learner',
           'require_ranges']

# Learners whose basis has no term for a prismatic joint (trig: 1, cos q, sin q per joint).
_REVOLUTE_ONLY = ('trig',)
# Joint states implying more than this times a URDF velocity limit contradict the stream.
# Not 1: the implied speed divides by the stamp difference, and a driver's stamps jitter
# (stamped on arrival at 1 kHz, 0.5 ms of jitter doubles a 1 ms step's speed).
VELOCITY_MARGIN = 2.0


@dataclass(frozen=True)
class CalibrationChain:
    """The chain to calibrate: the URDF chain narrowed to the workspace, its names and ranges."""

    chain: UrdfChain

    @property
    def joint_names(self) -> list:
        """Return the chain's joint names, base to tip (the learner's joint order)."""
        return self.chain.joint_names

    @property
    def lower(self) -> np.ndarray:
        """Return the lower ends of the calibration workspace."""
        return self.chain.lower

    @property
    def upper(self) -> np.ndarray:
        """Return the upper ends of the calibration workspace."""
        return self.chain.upper

    def joint_speeds(self, max_joint_speed: Sequence[float]) -> list:
        """
        Return the per-joint speed limits: max_joint_speed, lowered to the URDF's limits.

        max_joint_speed is one value or one per joint; a joint whose URDF states a velocity
        limit gets at most VELOCITY_MARGIN times it.  Another count of values is returned
        as given, for the pairing's check to name.
        """
        n = len(self.joint_names)
        if len(max_joint_speed) not in (1, n):
            return list(max_joint_speed)
        speeds = np.broadcast_to(np.asarray(max_joint_speed, dtype=float), (n,))
        urdf = np.array([j.velocity for j in self.chain.joints]) * VELOCITY_MARGIN
        return np.minimum(speeds, urdf).tolist()

    def joint_params(self, params: Mapping[str, Any]) -> dict:
        """
        Return `params` (a node's) with joint_names, joint_lower, joint_upper of the chain.

        A max_joint_speed among them is lowered per joint to the URDF velocity limits.
        """
        extra = {}
        if 'max_joint_speed' in params:
            extra['max_joint_speed'] = self.joint_speeds(params['max_joint_speed'])
        return {**params, 'joint_names': self.joint_names, 'joint_lower': self.lower.tolist(),
                'joint_upper': self.upper.tolist(), **extra}


def check_learner(chain, learner: str) -> None:
    """Raise RobotFileError if learner type `learner` cannot learn a URDF chain `chain`."""
    if learner == 'dh':
        raise RobotFileError(f'{chain.name}: learner dh calibrates DH parameters, and a URDF '
                             'robot has none: use psom, gmm or trig')
    prismatic = chain.prismatic_joints
    if learner in _REVOLUTE_ONLY and prismatic:
        raise RobotFileError(f'{chain.name}: learner {learner} learns revolute joints only, and '
                             f'{", ".join(prismatic)} is prismatic: use psom or gmm')


def require_ranges(chain: UrdfChain) -> None:
    """Raise RobotFileError if a joint has no finite range (continuous, no workspace)."""
    if chain.unbounded_joints:
        raise RobotFileError(
            f'{chain.name}: continuous joint(s) {", ".join(chain.unbounded_joints)} have no '
            'limits: give a calibration workspace (joint_lower/joint_upper)')


def calibration_chain(description: str, base_link: str = '', tip_link: str = '',
                      joint_names: Sequence[str] = (), lower: Sequence[float] = (),
                      upper: Sequence[float] = (), learner: Optional[str] = 'psom',
                      source: str = 'robot_description') -> CalibrationChain:
    """
    Return the chain to calibrate from a URDF and the node's parameters, or raise.

    Empty base_link / tip_link take the URDF defaults (root; the only tip), empty joint_names
    the chain's joints, empty lower/upper the URDF limits.  Given joint_names must be the
    chain's joints base to tip; given lower and upper must both be given.  `learner` None
    (the evaluator, which learns nothing) skips the learner check.
    """
    chain = chain_from_urdf(description, base_link or None, tip_link or None, source=source)
    if list(joint_names) and list(joint_names) != chain.joint_names:
        raise RobotFileError(
            f'{source}: joint_names {list(joint_names)} are not the joints of the chain '
            f'{chain.base_link} -> {chain.tip_link}, base to tip: {chain.joint_names}')
    if len(lower) or len(upper):
        if not (len(lower) and len(upper)):
            raise RobotFileError('give both joint_lower and joint_upper (or neither)')
        chain = chain.with_workspace(lower, upper)
    require_ranges(chain)
    if learner is not None:
        check_learner(chain, learner)
    return CalibrationChain(chain)


class DescriptionGate:
    """
    The robot of a node: the first description it is offered, checked; later ones compared.

    `offer` returns the CalibrationChain of the first description (or raises RobotFileError:
    the node cannot start), and None for every later one: a repeat (a restarted
    robot_state_publisher) silently, a different text with a `warn` saying it is refused.
    """

    def __init__(self, base_link: str = '', tip_link: str = '', joint_names: Sequence[str] = (),
                 lower: Sequence[float] = (), upper: Sequence[float] = (),
                 learner: Optional[str] = 'psom',
                 warn: Callable[[str], None] = lambda text: None):
        self._settings = {'base_link': base_link, 'tip_link': tip_link,
                          'joint_names': joint_names, 'lower': lower, 'upper': upper,
                          'learner': learner}
        self._warn = warn
        self.text: Optional[str] = None       # the description in use
        self.source = ''
        self.refused = 0

    def offer(self, text: str, source: str) -> Optional[CalibrationChain]:
        """Take a description from `source`: its chain if it is the first, else None."""
        if self.text is None:
            chain = calibration_chain(text, source=source, **self._settings)
            self.text, self.source = text, source
            return chain
        if text != self.text:
            self.refused += 1
            self._warn(f'{source}: a different robot description, refused: still calibrating '
                       f'the robot of {self.source} (restart the node to change robots)')
        return None
