"""
A residual lag between the joint states and the poses they are paired with, and its undoing.

A pose taken at time t paired with the joint state of time t - lag is off by about
J(q) q' lag: at 1 rad/s per joint a lag of 4 ms is about 4.5 mm on paper5, twenty times
the tracker noise, and it does not average out (along a trajectory the velocity at a
configuration has no zero mean: near a joint limit the arm moves away from it), so a map
learned from such pairs is off by mm wherever the arm moves.  A timing estimator before
the learner (calibration.time_offset) leaves a residual, and a tracker stamped on arrival
wanders.  So the learner estimates what is left, from its own stream:

* given the joints' velocity at the sample (a live pairing has it from the joint states
  around the pose's time), the joint state at the pose's time is q + lag q';
* given only stamps (`kdecomp adapt`: the pairs alone), each sample is held until the
  next one arrives: the joint state at the pose's time is
  then interpolated between the sample and its neighbour on the side the lag points to
  (the next one for a positive lag), as a pairing does.  Extrapolating from the previous
  sample instead is wrong at every corner of the motion (a joint reaching its target):
  paper5 trig, intact, +4 ms, 20,000 samples: 0.20 mm at worst, 0.077 interpolating;
* neighbours count only within `max_gap` s and `max_step` rad (a velocity only when
  max_lag of it is within max_step): i.i.d. samples, jumps and gaps after an occlusion
  are learned as they are;
* the model's pose velocity over that interval, v = (F(q_b) - F(q_a)) / dt, is J q'
  without a Jacobian, and the residual e = pose - F(q) is about v lag: so
  lag = sum(e . v) / sum(v . v) over the recent `window` samples (exponential forgetting:
  a wandering lag is followed), clipped to `max_lag`, and used only when it explains at
  least `MIN_EXPLAINED` of the residuals' variance (after a deformation they are the
  model's error);
* until `SETTLE_PAIRS` moving pairs (a lag up to `max_lag` would move the pose beyond
  `tolerance`) are in the estimate, moving samples only feed it:
  the learner waits for it (`held_for_lag`), as the live pairing waits for its time
  offset;
* the model then fits the corrected pairs, so the residual it leaves is the lag not
  corrected yet: learning and estimating alternate towards the joint least-squares fit of
  the map and the lag.
"""

from dataclasses import dataclass
from typing import NamedTuple, Optional, Tuple

import numpy as np

__all__ = ['Held', 'ResidualLag', 'Stamped']

# Pairs a new estimate needs before it is used, and before moving samples are learned:
# learned before, they teach the model the lag (paper5 trig, intact, -4 ms: 0.6 mm after
# 100 samples).
SETTLE_PAIRS = 200
# The share of the residuals' variance a lag must explain to be used: noise alone
# explains about 1 / window of it, a lag of a few ms nearly all once the model has
# adapted (paper5, encoders +5 deg, +4 ms: PSOM 1.7 mm at 0.1, 2.5 at 0.25).
MIN_EXPLAINED = 0.1


@dataclass
class Stamped:
    """A sample with its pose's time (s) and the model's flattened pose at its q."""

    q: np.ndarray
    T: np.ndarray
    stamp: float
    predicted: np.ndarray


class Held(NamedTuple):
    """A sample released by ResidualLag.push, now that its neighbours in time are known."""

    sample: Stamped
    q: np.ndarray                        # the joint state at the pose's time
    # The model's pose velocity there, from the neighbour on the lag's side (None: none).
    pose_velocity: Optional[np.ndarray]
    # The joints' rate (rad/s) to that neighbour (None: none).
    rate: Optional[np.ndarray]
    # The change of that velocity across the sample (None: a neighbour is missing).
    turn: Optional[np.ndarray]
    # The model's pose step to that neighbour, |later - earlier|^2 (None: none).  Moving
    # samples are weighed by it: taken on the other side, it weighed most the samples at a
    # corner of the motion, where the velocity on the lag's side tells the lag least
    # (paper8 trig, intact, +4 ms, noise-free: 3.67 ms and 0.035 mm, -4 ms: -4.0 and 0.004).
    step: Optional[float]


class ResidualLag:
    """Running least-squares estimate of the lag (s) of the joint states behind the poses."""

    def __init__(self, window: float = 500.0, max_lag: float = 0.05,
                 max_gap: float = 0.1, max_step: float = 0.2, tolerance: float = 1e-3):
        for name, value in (('window', window), ('max_lag', max_lag), ('max_gap', max_gap),
                            ('max_step', max_step), ('tolerance', tolerance)):
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be a finite number > 0, got {value}')
        self.forgetting = 1.0 - 1.0 / max(1.0, float(window))
        self.max_lag = float(max_lag)
        self.max_gap = float(max_gap)
        self.max_step = float(max_step)
        self.tolerance = float(tolerance)
        self.reset()

    def reset(self) -> None:
        """Forget the estimate and the samples held."""
        self.lag = 0.0
        self.pairs = 0
        self._ev = 0.0
        self._vv = 0.0
        self._ee = 0.0
        self._before: Optional[Stamped] = None
        self._held: Optional[Stamped] = None

    def push(self, sample: Stamped, side: Optional[float] = None) -> Optional[Held]:
        """
        Hold `sample`; return the sample held before it, now that its neighbours are known.

        None when nothing was held.  `side` is the lag whose sign picks the neighbour when
        another estimate than this one's is in use (core.lag_bias); q is corrected by this
        one's.  Where v changes (a joint arriving, a new target) a lag L moves the pose by
        up to |turn| L more than v L says.
        """
        ready, before = self._held, self._before
        self._before, self._held = ready, sample
        if ready is None:
            return None
        velocities = [self._velocity(a, b) for a, b in ((before, ready), (ready, sample))]
        lag = self.lag if side is None else side
        velocity = velocities[1] if lag >= 0.0 else velocities[0]
        if velocity is None:
            return Held(ready, ready.q, None, None, None, None)
        q_rate, pose_velocity, step = velocity
        turn = (None if None in velocities
                else velocities[1][1] - velocities[0][1])
        return Held(ready, ready.q + self.lag * q_rate, pose_velocity, q_rate, turn, step)

    def _velocity(self, earlier: Optional[Stamped], later: Stamped
                  ) -> Optional[Tuple[np.ndarray, np.ndarray, float]]:
        """Return (joint rate, pose velocity, pose step^2) between two samples, None: no motion."""
        if earlier is None:
            return None
        dt = later.stamp - earlier.stamp
        if not (0.0 < dt <= self.max_gap) or np.max(np.abs(later.q - earlier.q)) > self.max_step:
            return None
        step = later.predicted - earlier.predicted
        return (later.q - earlier.q) / dt, step / dt, float(step @ step)

    def at_pose(self, q: np.ndarray, velocity: np.ndarray) -> Optional[np.ndarray]:
        """
        Return the joint state at the pose's time from q and the joints' velocity (rad/s).

        None when the velocity is a jump, not a motion (over max_lag it would travel more
        than max_step): the sample has no neighbour to tell the motion.
        """
        if np.max(np.abs(velocity)) * self.max_lag > self.max_step:
            return None
        return q + self.lag * velocity

    def moving(self, pose_velocity: np.ndarray) -> bool:
        """Whether a lag up to max_lag would move the pose beyond `tolerance` at this speed."""
        return float(np.linalg.norm(pose_velocity)) * self.max_lag > self.tolerance

    def update(self, residual: np.ndarray, pose_velocity: np.ndarray) -> None:
        """
        Add a learned sample: its residual at the corrected q and its pose velocity v.

        At the q as given the residual is about this one plus v lag (to first order, with
        the current model, without evaluating it there).
        """
        given = residual + self.lag * pose_velocity
        # Counted either way: with a model far off, waiting for the estimate must end.
        self.pairs += self.moving(pose_velocity)
        # A residual no lag up to max_lag can make tells nothing of the lag: it is the
        # model's error (after a deformation, an encoder shift J dq even looks like J q').
        if np.linalg.norm(given) <= np.linalg.norm(pose_velocity) * self.max_lag + self.tolerance:
            self._ev = self.forgetting * self._ev + float(given @ pose_velocity)
            self._vv = self.forgetting * self._vv + float(pose_velocity @ pose_velocity)
            self._ee = self.forgetting * self._ee + float(given @ given)
        self._estimate()

    def _estimate(self) -> None:
        # Used only when it explains the residuals: after a deformation they are the
        # model's error, which a lag fitted to them would only add to (paper5 PSOM,
        # encoders +5 deg, 0 ms: 1.24 mm, 1.40 with the lag always used).
        self.lag = (float(np.clip(self._ev / self._vv, -self.max_lag, self.max_lag))
                    if self.settled and self.explained >= MIN_EXPLAINED else 0.0)

    @property
    def explained(self) -> float:
        """Return the share of the residuals' variance the lag estimate explains (0: no data)."""
        if not (self._vv > 0.0 and self._ee > 0.0):
            return 0.0
        return self._ev ** 2 / (self._vv * self._ee)

    @property
    def settled(self) -> bool:
        """Whether the estimate has seen enough pairs to be used."""
        return self.pairs >= SETTLE_PAIRS

    def move(self, seconds: float) -> None:
        """Move the lag left with the pairing, whose time offset grew by `seconds`."""
        # The residuals at the q as given change by v seconds.  Without an estimate in use
        # none is made up: the offset that moved the pairing was fitted to the same
        # streams, so what it left is as unknown as before.
        self._ee += 2.0 * seconds * self._ev + seconds ** 2 * self._vv
        self._ev += seconds * self._vv
        self._estimate()
