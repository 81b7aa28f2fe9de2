"""
Online estimate of the time offset between a tracker's stamps and the joint states'.

A tracker's stamp lags the capture of its pose by its latency when it is stamped on arrival
(5-20 ms for motion capture), and its clock may differ from the driver's.  Pairing a pose
with the joints at its stamp pairs it with where the arm was a few ms later: at 0.5 m/s that
is 0.5 mm per ms, more than the model error being learned.

Why the model: without one the offset is not identifiable from one smooth move (any
monotone move is some function of the joints at any lag), and aligning joint speed with
tracked speed is biased by the Jacobian's change along the move (several ms measured).
With the model K (available once the offline phase is done, which itself needs no offset:
its observations are taken at rest), the tracked position at stamp t is
p(t) = K(q(t - L)); at a trial lag L0 = L - d the residual r = p - K(q(t - L0)) is, to first
order, -d v(t) with v the tracked velocity (central differences of the poses).  So d is a
linear least-squares fit of r on v over the window; a few Gauss-Newton steps converge.  A
model error (a tool offset not yet learned) varies slowly along the path: it is taken out
with the mean of r and v over half-second chunks (measured: a model 2-4 mm off biases the
estimate by < 0.5 ms, an exact one by < 0.1 ms, with 0.2 mm tracker noise).

The value in use switches to an estimate only once it is confident: its standard error
below `max_std_error`, the fit's residual below `max_residual` (the model describes the
arm) and the last `agreeing` estimates within `agreement` of each other.

It is fed the pairs (`add_pair`), at the tracker's rate, not every joint state: a pair's
joints, interpolated at the pose's capture time under the offset in use, are a sample of
the joint trajectory like any joint state, and the fit interpolates between those samples
at its trial lags.  That costs nothing per joint state (at 1 kHz, a quarter of the
learner's pairing work was feeding this window) and a quarter of the window's size at a
250 Hz tracker; between samples a few ms apart a smooth trajectory is a line to far below
the tracker's noise.  Only the poses that paired (bracketed, not stale) enter the fit.
"""

from collections import deque
from dataclasses import dataclass
from typing import Callable, Deque, Optional, Tuple

import numpy as np

__all__ = ['OffsetEstimate', 'PositionModel', 'TimeOffsetEstimator', 'fit_offset']

# q (m, n) -> predicted end-effector positions (m, 3), m
PositionModel = Callable[[np.ndarray], np.ndarray]

_MIN_POSES = 50             # poses in the window before an estimate means anything
# s: residual and velocity are taken relative to their mean over chunks this long, which
# removes most of a model error varying with q (slow in time); 0.5 s keeps the bias of a
# model a few mm off below 0.5 ms while the acceleration within a chunk still carries the lag.
_CHUNK = 0.5
_ITERATIONS = 4             # Gauss-Newton steps: the first one is within ~1 % of the lag


@dataclass(frozen=True)
class OffsetEstimate:
    """One estimate over a window: the lag (s), its standard error (s), the residual (m)."""

    offset: float
    std_error: float
    residual_rms: float
    poses: int


def _interpolate(t: np.ndarray, joint_t: np.ndarray, joint_q: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(t, joint_t, joint_q[:, j]) for j in range(joint_q.shape[1])],
                    axis=-1)


def _demean(x: np.ndarray, chunks: np.ndarray) -> np.ndarray:
    """Subtract from each row the mean of its chunk (chunks: non-decreasing labels)."""
    _, first, count = np.unique(chunks, return_index=True, return_counts=True)
    sums = np.add.reduceat(x, first, axis=0)
    return x - np.repeat(sums / count[:, None], count, axis=0)


def fit_offset(pose_t: np.ndarray, positions: np.ndarray, joint_t: np.ndarray,
               joint_q: np.ndarray, model: PositionModel, start: float,
               max_offset: float) -> Optional[OffsetEstimate]:
    """
    Return the lag best explaining the tracked positions by the model, or None.

    pose_t (m,) and joint_t (N,) are increasing times in s from a common origin, positions
    (m, 3) the tracked end-effector positions, joint_q (N, n) the joints.  None when fewer
    than _MIN_POSES poses overlap the joints, nothing moves or the fit leaves
    [-max_offset, max_offset].
    """
    velocity = (positions[2:] - positions[:-2]) / (pose_t[2:] - pose_t[:-2])[:, None]
    t, p = pose_t[1:-1], positions[1:-1]
    lag = float(start)
    for _ in range(_ITERATIONS):
        inside = (t - lag >= joint_t[0]) & (t - lag <= joint_t[-1])
        if np.count_nonzero(inside) < _MIN_POSES:
            return None
        v = velocity[inside]
        residual = p[inside] - model(_interpolate(t[inside] - lag, joint_t, joint_q))
        chunks = np.floor((t[inside] - t[0]) / _CHUNK).astype(int)
        residual = _demean(residual, chunks)
        v = _demean(v, chunks)
        signal = float(np.sum(v * v))
        if signal <= 0:
            return None
        step = -float(np.sum(residual * v)) / signal
        lag += step
        if abs(lag) > max_offset:
            return None
    left = residual + step * v
    dof = max(left.size - 4, 1)
    rms = float(np.sqrt(np.sum(left * left) / dof))
    return OffsetEstimate(lag, rms / np.sqrt(signal), rms, int(np.count_nonzero(inside)))


class TimeOffsetEstimator:
    """Keep a window of both streams; refine the offset in use once an estimate is sure."""

    def __init__(self, initial: float = 0.0, window: float = 30.0, max_offset: float = 0.25,
                 max_std_error: float = 0.0002, max_residual: float = 0.001,
                 agreement: float = 0.0005, agreeing: int = 3):
        if min(window, max_offset, max_std_error, max_residual, agreement) <= 0:
            raise ValueError('window, max_offset, max_std_error, max_residual and agreement '
                             'must be > 0')
        if agreeing < 1:
            raise ValueError(f'agreeing must be >= 1, got {agreeing!r}')
        self.offset = float(initial)          # s, the value in use
        self.window_ns = int(window * 1e9)
        self.max_offset = float(max_offset)
        self.max_std_error = float(max_std_error)
        self.max_residual = float(max_residual)
        self.agreement = float(agreement)
        self.confident = False
        self.last: Optional[OffsetEstimate] = None
        self._recent: Deque[float] = deque(maxlen=int(agreeing))
        self._joints: Deque[Tuple[int, np.ndarray]] = deque()
        self._poses: Deque[Tuple[int, np.ndarray]] = deque()

    @property
    def offset_ms(self) -> float:
        """Return the offset in use, ms (what the status reports as time_offset_ms)."""
        return self.offset * 1e3

    def add_pair(self, stamp_ns: int, joint_stamp_ns: int, q: np.ndarray,
                 position: np.ndarray) -> None:
        """
        Take a pair: the pose's stamp and position (3,) m, its joints q at `joint_stamp_ns`.

        Pose stamps increase.  The joint stamps do too, except after the offset in use
        changed (they are the pose stamps minus it): joint samples at or after the new one
        are then dropped, so the joint series the fit interpolates stays increasing.
        """
        while self._joints and self._joints[-1][0] >= joint_stamp_ns:
            self._joints.pop()
        self._joints.append((int(joint_stamp_ns), q))
        self._poses.append((int(stamp_ns), position))
        while self._poses[0][0] < stamp_ns - self.window_ns:
            self._poses.popleft()
        margin = self.window_ns + int(2 * self.max_offset * 1e9)
        while self._joints[0][0] < joint_stamp_ns - margin:
            self._joints.popleft()

    def clear(self) -> None:
        """Forget the window (after a clock jump, or when the model was replaced)."""
        self._joints.clear()
        self._poses.clear()
        self._recent.clear()

    def estimate(self, model: PositionModel) -> Optional[OffsetEstimate]:
        """Return the estimate over the current window (None without motion or data)."""
        if len(self._poses) < _MIN_POSES + 2 or len(self._joints) < 2:
            return None
        origin = self._poses[0][0]
        return fit_offset((np.array([s for s, _ in self._poses]) - origin) / 1e9,
                          np.stack([p for _, p in self._poses]),
                          (np.array([s for s, _ in self._joints]) - origin) / 1e9,
                          np.stack([q for _, q in self._joints]), model, self.offset,
                          self.max_offset)

    def update(self, model: PositionModel) -> bool:
        """Estimate over the window; switch to it when confident.  Return True on a switch."""
        self.last = self.estimate(model)
        if (self.last is None or not self.last.std_error <= self.max_std_error
                or not self.last.residual_rms <= self.max_residual):
            self._recent.clear()
            return False
        self._recent.append(self.last.offset)
        if len(self._recent) < self._recent.maxlen or np.ptp(self._recent) > self.agreement:
            return False
        self.confident = True
        changed = self.last.offset != self.offset
        self.offset = self.last.offset
        return changed
