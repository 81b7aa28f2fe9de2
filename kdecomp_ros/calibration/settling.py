"""
Settled observations for the offline phase on real streams.

A real arm commanded to a grid node approaches it, overshoots a little and settles within
its controller's residual; its tracker keeps publishing noisy poses meanwhile.  A target is
reached once the joints have stayed within `tolerance` (rad, every joint) of it for
`settle_time`; the observation is then the average of the poses captured in that window
(at least `settle_poses`), less noisy than any one pose: the mean position and the chordal
L2 mean rotation (the rotation nearest the sum of the rotations).

The settled joints miss the node by up to the tolerance.  The observation carries the mean
measured joints with the mean pose, so a learner that takes any input (trig) learns it at
the measured joints, and `correct_to_node` moves it to the node to first order for a
learner bound to its grid (PSOM); it is never silently attributed to the node.
"""

from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np

__all__ = ['Observation', 'SettleConfig', 'SettleDetector', 'correct_to_node', 'mean_pose',
           'nearest_rotation']


@dataclass(frozen=True)
class SettleConfig:
    """When a target counts as reached (tolerance rad, settle_time s)."""

    tolerance: float = 0.002
    settle_time: float = 0.3
    settle_poses: int = 5
    # s: poses captured in the window's first `latency_guard` are not averaged.  A tracker
    # stamping on arrival with a latency not yet known (time offset 0 before it is
    # estimated) shows the arm up to that latency earlier, when it may still have moved.
    latency_guard: float = 0.05

    def __post_init__(self):
        """Refuse values the detection cannot work with (ValueError naming the field)."""
        if not self.tolerance > 0:
            raise ValueError(f'settle_tolerance must be > 0, got {self.tolerance!r}')
        if not self.settle_time >= 0:
            raise ValueError(f'settle_time must be >= 0, got {self.settle_time!r}')
        if self.settle_poses < 1:
            raise ValueError(f'settle_poses must be >= 1, got {self.settle_poses!r}')
        if not 0 <= self.latency_guard <= self.settle_time:
            raise ValueError(f'latency_guard must be in [0, settle_time], got '
                             f'{self.latency_guard!r}')


@dataclass(frozen=True)
class Observation:
    """A settled observation: mean measured joints `q`, mean pose `T` and what it came from."""

    target: np.ndarray
    q: np.ndarray
    T: np.ndarray
    poses: int
    joint_states: int
    start_ns: int               # the settled window, joint-state time
    end_ns: int


def nearest_rotation(M: np.ndarray) -> np.ndarray:
    """Return the rotation nearest (Frobenius) to a 3x3 matrix: its SVD projection onto SO(3)."""
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def mean_pose(T: np.ndarray) -> np.ndarray:
    """Return the mean of poses (N, 4, 4): mean position, chordal L2 mean rotation."""
    out = np.eye(4)
    out[:3, :3] = nearest_rotation(np.sum(T[:, :3, :3], axis=0))
    out[:3, 3] = np.mean(T[:, :3, 3], axis=0)
    return out


def correct_to_node(observation: Observation, node: np.ndarray,
                    derivative: np.ndarray) -> np.ndarray:
    """
    Return the observed pose moved from the measured joints to `node`, to first order.

    `derivative` (n, 4, 4) is dT/dq_j at the measured joints, from any kinematic model of
    the arm (the nominal one will do: the correction is the controller's residual, a mrad
    or so, times the derivative, so the model's error enters only as the product of two small
    quantities: measured, 1.6 mm at a 1.8 mrad residual becomes 0.02 mm with a nominal model
    a few mm off, test/test_settling.py).
    """
    step = np.asarray(node, dtype=float) - observation.q
    T = observation.T + np.tensordot(step, derivative, axes=1)
    out = np.eye(4)
    out[:3, :3] = nearest_rotation(T[:3, :3])
    out[:3, 3] = T[:3, 3]
    return out


class SettleDetector:
    """Wait for the joints to settle at a target; collect the poses captured meanwhile."""

    def __init__(self, config: SettleConfig = SettleConfig(), time_offset_ns: int = 0):
        self.config = config
        self.time_offset_ns = int(time_offset_ns)    # pose stamp - capture time, ns
        self._settle_ns = int(round(config.settle_time * 1e9))
        self._guard_ns = int(round(config.latency_guard * 1e9))
        self.target: Optional[np.ndarray] = None
        self._since: Optional[int] = None            # first joint stamp of the settled run
        self._joints: List[Tuple[int, np.ndarray]] = []
        self._poses: List[Tuple[int, np.ndarray]] = []
        self._latest: Optional[int] = None
        self.last_q: Optional[np.ndarray] = None

    def start(self, target: np.ndarray) -> None:
        """Await a new target: everything seen so far is forgotten."""
        self.target = np.asarray(target, dtype=float)
        self._since, self._latest = None, None
        self._joints, self._poses = [], []

    def add_joint_state(self, stamp_ns: int, q: np.ndarray) -> None:
        """Take an accepted joint state (the node's joints, stamps increasing)."""
        q = np.asarray(q, dtype=float)
        self.last_q, self._latest = q, int(stamp_ns)
        if self.target is None:
            return
        if np.max(np.abs(q - self.target)) > self.config.tolerance:
            self._since = None                    # moving, or left the tolerance: start over
            self._joints, self._poses = [], []
            return
        if self._since is None:
            self._since = int(stamp_ns)
            # Poses captured before the run began cannot count.
            self._poses = [(t, T) for t, T in self._poses if t >= self._since]
        self._joints.append((int(stamp_ns), q))

    def add_pose(self, stamp_ns: int, T: np.ndarray) -> None:
        """Take an accepted tracker pose (stamps increasing); kept if captured while settled."""
        if self.target is None:
            return
        capture = int(stamp_ns) - self.time_offset_ns
        # A pose captured after the newest joint state is kept: the joints may yet show
        # the arm settled then (the tracker and the driver arrive in any order).
        if self._since is None and (self._latest is None or capture <= self._latest):
            return
        if self._since is not None and capture < self._since:
            return
        self._poses.append((capture, np.asarray(T, dtype=float)))

    def observation(self) -> Optional[Observation]:
        """Return the observation once the target is reached with enough poses, else None."""
        if self._since is None or self._latest - self._since < self._settle_ns:
            return None
        poses = [T for t, T in self._poses
                 if self._since + self._guard_ns <= t <= self._latest]
        if len(poses) < self.config.settle_poses:
            return None
        q = np.mean([q for _, q in self._joints], axis=0)
        return Observation(self.target, q, mean_pose(np.stack(poses)), len(poses),
                           len(self._joints), self._since, self._latest)

    @property
    def within(self) -> bool:
        """Tell whether the newest joint state is within tolerance of the target."""
        return self._since is not None

    @property
    def settled(self) -> bool:
        """Tell whether the joints have been within tolerance for settle_time."""
        return self._since is not None and self._latest - self._since >= self._settle_ns
