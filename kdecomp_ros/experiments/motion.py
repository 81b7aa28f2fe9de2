"""
How the arm moves while it is learned online: the stream of (joint state, pose) pairs.

* `random`: every sample an independent uniform random configuration (the paper's Section
  V-B stream and today's default).
* `trajectory`: what a robot program does.  Every `segment_s` seconds a new uniform random
  target is commanded and each joint moves towards it at `joint_speed` rad/s (each joint
  clipped to that speed on its own, so joints arrive at different times); the tracker is
  sampled at `sample_hz`.  Consecutive samples are therefore strongly correlated and one
  segment covers only a line through joint space.

`stamp_error_ms` L pairs each pose with the joint state L ms earlier on the trajectory
(L < 0: later, as with a tracker stamped on arrival): a residual timing error the learner
must tolerate.  It needs a trajectory; i.i.d. samples have no neighbours in time.  The
learner is given the poses' times (`Motion.stamps`) as a live one is given their stamps.
"""

from dataclasses import asdict, dataclass
import math
from typing import Optional, Tuple

import numpy as np

from ..core.robot import Robot

__all__ = ['MOTIONS', 'Motion', 'motion_stream']

MOTIONS = ('random', 'trajectory')


@dataclass(frozen=True)
class Motion:
    """A motion model and its parameters (seconds, rad/s, Hz, ms)."""

    kind: str = 'random'
    segment_s: float = 1.5
    joint_speed: float = 1.0
    sample_hz: float = 117.0
    stamp_error_ms: float = 0.0

    def __post_init__(self):
        if self.kind not in MOTIONS:
            raise ValueError(f'motion must be one of {MOTIONS}, got {self.kind!r}')
        for name in ('segment_s', 'joint_speed', 'sample_hz'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be a finite number > 0, got {value}')
        if not math.isfinite(self.stamp_error_ms):
            raise ValueError(f'stamp_error_ms must be finite, got {self.stamp_error_ms}')
        if self.kind == 'random' and self.stamp_error_ms != 0.0:
            raise ValueError('a stamp error needs --motion trajectory (i.i.d. samples have '
                             'no neighbours in time)')

    def stamps(self, count: int) -> Optional[np.ndarray]:
        """Return the poses' times (s) of a stream of `count`, None for i.i.d. samples."""
        return None if self.kind == 'random' else np.arange(count) / self.sample_hz

    def to_dict(self) -> dict:
        """Return the parameters as a JSON-ready dict."""
        return asdict(self)


def motion_stream(motion: Motion, robot: Robot, count: int,
                  rng: np.random.Generator) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return (paired, observed), each (count, n): the joint states the learner is given.

    `observed` are the configurations the poses were taken at, `paired` the joint states
    paired with them (equal unless there is a stamp error).
    """
    if motion.kind == 'random':
        q = robot.random_configurations(count, rng)
        return q, q
    times = motion.stamps(count)
    segments = int(times[-1] // motion.segment_s) + 2
    targets = robot.random_configurations(segments, rng)
    starts = np.empty_like(targets)
    starts[0] = robot.random_configurations(1, rng)[0]
    reach = motion.joint_speed * motion.segment_s
    for k in range(1, segments):
        starts[k] = starts[k - 1] + np.clip(targets[k - 1] - starts[k - 1], -reach, reach)

    def at(t: np.ndarray) -> np.ndarray:
        # Before the first target the arm rests at its start.
        t = np.maximum(t, 0.0)
        k = np.minimum((t // motion.segment_s).astype(int), segments - 1)
        elapsed = (t - k * motion.segment_s)[:, None] * motion.joint_speed
        return starts[k] + np.clip(targets[k] - starts[k], -elapsed, elapsed)

    return at(times - motion.stamp_error_ms / 1000.0), at(times)
