"""
The serial-chain interface shared by the DH robots (robot.py) and the URDF chains (urdf_chain.py).

Everything outside the simulator sees a robot only through this interface: joint names and
ranges, batched forward kinematics, random configurations and the deformations that return a
new robot.  A subclass is a frozen dataclass with `joints` (each with name, lower, upper) and
`tool`, and supplies the per-joint transforms; the product, the fixed end transform and the
tool translation are composed here once.
"""

from dataclasses import replace
from typing import Sequence

import numpy as np

__all__ = ['SerialChain']


class SerialChain:
    """A serial chain base to tip: pose = L_1(q_1) ... L_n(q_n) E, then the tool translation."""

    joints: tuple
    tool: np.ndarray

    @property
    def n(self) -> int:
        """Return the number of (movable) joints."""
        return len(self.joints)

    @property
    def joint_names(self) -> list:
        """Return the joint names, base to tip."""
        return [j.name for j in self.joints]

    @property
    def lower(self) -> np.ndarray:
        """Return the lower ends of the joint ranges (rad, or m for prismatic joints)."""
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        """Return the upper ends of the joint ranges (rad, or m for prismatic joints)."""
        return np.array([j.upper for j in self.joints])

    def link_transforms(self, q: np.ndarray) -> np.ndarray:
        """Return the per-joint transforms L_i(q_i), shape (N, n, 4, 4)."""
        raise NotImplementedError

    def end_transform(self) -> np.ndarray:
        """Return the fixed transform E after the last joint (identity unless overridden)."""
        return np.eye(4)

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
        out = out @ self.end_transform()
        out[:, :3, 3] += out[:, :3, :3] @ self.tool
        return out[0] if single else out

    def random_configurations(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform random configurations inside the joint ranges, shape (count, n)."""
        lower, upper = self.lower, self.upper
        unbounded = [name for name, lo, hi in zip(self.joint_names, lower, upper)
                     if not (np.isfinite(lo) and np.isfinite(hi))]
        if unbounded:
            raise ValueError(f'joints {", ".join(unbounded)} have no finite range: '
                             'give a calibration workspace (joint_lower/joint_upper)')
        return rng.uniform(lower, upper, size=(count, self.n))

    def with_tool(self, xyz: Sequence[float]) -> 'SerialChain':
        """Add a translation of the end effector in the last frame (tool use)."""
        return replace(self, tool=self.tool + np.asarray(xyz, dtype=float))
