"""
Load shedding of the sample streams, newest wins (ROS-free).

A driver at 1 kHz or more can outrun the learner on a loaded machine.  Then the node takes
every joint state and pose waiting at once (ros/drain.py) and hands them here as one
batch: every one of them still reaches the pairing (interpolation needs them all), but only
the newest joint state is answered, at most `predicted_pose_rate_hz` times a second, and
of the pairs waiting to be learned only the newest `learn_buffer` are kept (a batch learns a
few of them, the session's LEARN_PER_BATCH, so that the next answer is not held back).  What was
skipped is counted (`predictions_skipped`, `poses_skipped` in the status) rather than
queued, so the latency of an answer stays bounded by one batch, not by the history depth.
"""

from collections import deque
from typing import Deque, Generic, Iterable, Iterator, TypeVar

__all__ = ['PairBuffer', 'PredictionThrottle']

T = TypeVar('T')


class PredictionThrottle:
    """
    Decides which joint state of a batch is answered: the newest, and not too often.

    `rate_hz` 0 answers the newest of every batch; otherwise at most one per 1 / rate_hz s
    of the receive clock.  `skipped` counts every accepted joint state left unanswered.
    """

    def __init__(self, rate_hz: float):
        if rate_hz < 0:
            raise ValueError(f'predicted_pose_rate_hz: {rate_hz} is negative')
        self.period_ns = int(round(1e9 / rate_hz)) if rate_hz > 0 else 0
        self.skipped = 0
        self._last_ns = None

    def take(self, count: int, now: int) -> bool:
        """Return whether to answer the newest of `count` accepted joint states at `now` ns."""
        if count <= 0:
            return False
        due = self._last_ns is None or now - self._last_ns >= self.period_ns
        if due:
            self._last_ns = now
        self.skipped += count - 1 if due else count
        return due


class PairBuffer(Generic[T]):
    """
    The pairs waiting to be learned: at most `capacity`, the oldest dropped and counted.

    `skipped` counts the pairs dropped because newer ones arrived before the learner got to
    them (the learner could not keep up).
    """

    def __init__(self, capacity: int):
        if capacity < 1:
            raise ValueError(f'learn_buffer: needs at least 1, got {capacity}')
        self._pairs: Deque[T] = deque()
        self.capacity = capacity
        self.skipped = 0

    def extend(self, pairs: Iterable[T]) -> None:
        """Add pairs, oldest first; drop (and count) the oldest beyond the capacity."""
        self._pairs.extend(pairs)
        while len(self._pairs) > self.capacity:
            self._pairs.popleft()
            self.skipped += 1

    def take(self, limit: int) -> Iterator[T]:
        """Yield up to `limit` waiting pairs, oldest first, removing each before it is yielded."""
        for _ in range(min(limit, len(self._pairs))):
            yield self._pairs.popleft()
