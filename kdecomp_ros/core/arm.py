"""
Arms: what the training schemes move and observe.

An arm moves to joint configurations and returns the end-effector poses it observes; that
is all the learning algorithms may use.  `SimulatedArm` stands in for a robot and its pose
tracker in the experiments (and inside the sim_arm node); the learner node provides its own
arm that commands a real or simulated robot over ROS.
"""

from typing import Protocol, runtime_checkable, Tuple

import numpy as np

from .robot import Robot
from .se3 import random_rotations

__all__ = ['Arm', 'MeasuringArm', 'SimulatedArm', 'add_pose_noise']


class Arm(Protocol):
    """Something that moves to configurations and observes end-effector poses."""

    def observe(self, q: np.ndarray) -> np.ndarray:
        """Move to each configuration of q (N, n) in turn; return observed poses (N, 4, 4)."""


@runtime_checkable
class MeasuringArm(Protocol):
    """
    An arm that also says where its joints really were at each observation.

    A real arm settles near a commanded configuration, missing it by the controller's
    residual; `observe` returns the pose attributed to the commanded configuration (moved
    there to first order when a model is known), while `take_measured` gives the raw
    observations at the measured joints, for learners that can use any configuration
    (trig's joint refinement).
    """

    def observe(self, q: np.ndarray) -> np.ndarray:
        """Move to each configuration of q (N, n) in turn; return poses at q (N, 4, 4)."""

    def take_measured(self) -> Tuple[np.ndarray, np.ndarray]:
        """Return and forget the measured joints (M, n) and raw poses (M, 4, 4) so far."""


def add_pose_noise(T: np.ndarray, position_std: float, orientation_std: float,
                   rng: np.random.Generator) -> np.ndarray:
    """Gaussian position noise (m, per axis) and random small rotations (rad, per axis)."""
    T = np.array(T, dtype=float)
    if position_std > 0:
        T[:, :3, 3] += rng.normal(0.0, position_std, size=(len(T), 3))
    if orientation_std > 0:
        T[:, :3, :3] = T[:, :3, :3] @ random_rotations(orientation_std, len(T), rng)
    return T


class SimulatedArm:
    """A simulated robot whose pose is observed with optional noise; counts its samples."""

    def __init__(self, robot: Robot, position_std: float = 0.0, orientation_std: float = 0.0,
                 rng: np.random.Generator = None):
        self.robot = robot
        self.position_std = position_std
        self.orientation_std = orientation_std
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.samples = 0

    def observe(self, q: np.ndarray) -> np.ndarray:
        """Observed poses at q (N, n); every row counts as one sample."""
        q = np.atleast_2d(q)
        self.samples += len(q)
        return add_pose_noise(self.robot.fk(q), self.position_std, self.orientation_std,
                              self.rng)
