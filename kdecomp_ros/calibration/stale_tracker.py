"""
Detection of a stale tracker: one holding its last frame, or one gone silent.

A motion-capture driver that loses the marker often keeps publishing its last pose,
bit-identical, with fresh stamps; learning those would teach the model that the arm does
not move.  A pose bit-identical to the previous one while the joints moved by more than
`motion_tolerance` (rad, any joint) between the two is stale: not to be learned, and the
condition `tracker_frozen` holds until a changed pose arrives.  While joint states keep
coming, no pose for `timeout` s is the condition `tracker_silent`.  Both are for a WARN in
the status naming them; times are the node clock's (arrival), not stamps.
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np

__all__ = ['StaleTracker', 'TrackerCondition']


@dataclass(frozen=True)
class TrackerCondition:
    """A stale-tracker condition: `key` for counting / the status, `detail` for the WARN."""

    key: str
    detail: str


class StaleTracker:
    """Watch the tracker's poses against the joints' motion."""

    def __init__(self, timeout: float = 1.0, motion_tolerance: float = 1e-3):
        if not timeout > 0 or not motion_tolerance >= 0:
            raise ValueError('tracker_timeout must be > 0 and motion_tolerance >= 0')
        self.timeout_ns = int(round(timeout * 1e9))
        self.motion_tolerance = float(motion_tolerance)
        self._q: Optional[np.ndarray] = None           # newest joints
        self._joint_ns: Optional[int] = None           # arrival of the newest joint state
        self._pose_ns: Optional[int] = None            # arrival of the newest pose
        self._pose_bytes: Optional[bytes] = None
        self._q_at_pose: Optional[np.ndarray] = None   # joints when that pose arrived
        self._watch_ns: Optional[int] = None           # since when poses are expected
        self.holding = False                           # the newest pose was stale
        self.frozen = 0                                # stale poses seen

    def add_joint_state(self, now_ns: int, q: np.ndarray) -> None:
        """Note an accepted joint state's arrival."""
        self._q = np.asarray(q, dtype=float)
        self._joint_ns = int(now_ns)
        if self._watch_ns is None:
            self._watch_ns = int(now_ns)

    def add_pose(self, now_ns: int, T: np.ndarray) -> bool:
        """Note a pose's arrival; return True when it is stale (must not be learned)."""
        self.pose_arrived(now_ns)
        return self.is_frozen(T, self._q)

    def pose_arrived(self, now_ns: int) -> None:
        """Note that a pose arrived (the tracker is not silent)."""
        self._pose_ns = int(now_ns)

    def is_frozen(self, T: np.ndarray, q: Optional[np.ndarray]) -> bool:
        """
        Return True when T repeats the previous pose bit for bit although the joints moved.

        `q` are the joints at the pose's capture (the pairing's interpolation), so a joint
        state refused or late around a move does not make a fresh pose look stale.
        """
        data = np.ascontiguousarray(T, dtype=float).tobytes()
        if data == self._pose_bytes and q is not None and self._q_at_pose is not None:
            # The reference stays the joints at the first copy: slow motion adds up.
            self.holding = bool(np.max(np.abs(q - self._q_at_pose)) > self.motion_tolerance)
            self.frozen += self.holding
            return self.holding
        self._pose_bytes = data
        self._q_at_pose = None if q is None else np.array(q, dtype=float)
        self.holding = False
        return False

    def condition(self, now_ns: int) -> Optional[TrackerCondition]:
        """Return the current condition, or None when the tracker looks alive."""
        if self.holding:
            return TrackerCondition('tracker_frozen', 'the tracker repeats a bit-identical '
                                    'pose while the joints move: holding its last frame? '
                                    '(marker occluded)')
        joints_alive = self._joint_ns is not None and now_ns - self._joint_ns <= self.timeout_ns
        since = self._pose_ns if self._pose_ns is not None else self._watch_ns
        if joints_alive and since is not None and now_ns - since > self.timeout_ns:
            silent = (now_ns - since) / 1e9
            return TrackerCondition('tracker_silent', f'no end-effector pose for {silent:.1f} s '
                                    'while joint states arrive')
        return None
