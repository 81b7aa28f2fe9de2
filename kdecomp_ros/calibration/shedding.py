"""
Load shedding of the sample streams, newest wins (ROS-free).

A driver at 1 kHz or more can outrun the learner on a loaded machine.  Then the node takes
every joint state and pose waiting at once (ros/drain.py) and hands them here as one batch:
every one of them still reaches the pairing (interpolation needs them all), but only the
newest joint states are answered (those published within `answer_window` of the newest: one
learning step at 1 kHz leaves one or two waiting, still fresh; a refit leaves fifty, most
of them stale; a driver that fell behind and sends a burst is not shed for it), or just the
newest at most `predicted_pose_rate_hz` times a second, and of the pairs waiting to be
learned only the newest `learn_buffer` are kept (a batch learns one of them, the
session's LEARN_PER_BATCH, so that the next answer is not held back).  What was skipped is
counted (`predictions_skipped`, `poses_skipped` in the status) rather than queued, so the
latency of an answer stays bounded by one batch, not by the history depth.

Before any of that, a tracker faster than `max_learn_rate_hz` has its pairs thinned
evenly to that rate (`LearnRate`, counted as `pairs_thinned`): not load shedding but what
the learner takes at any load.  Online learning is tuned and measured per sample, at the
117 Hz of issue 11's trajectories (its memory ages, anchor periods, probation and refits
are counted in samples), so a 250 Hz tracker would halve all of them in seconds; and
consecutive poses of a smooth trajectory 4 ms apart add little, while each learning step
costs ~1.7 ms of CPU (paper5 PSOM, concurrent).
"""

from collections import deque
from typing import Deque, Generic, Iterable, Iterator, List, Optional, Sequence, TypeVar

__all__ = ['LearnRate', 'PairBuffer', 'PredictionThrottle', 'publication_times']

T = TypeVar('T')


def publication_times(stamps: Sequence[int],
                      published: Sequence[Optional[int]]) -> List[int]:
    """
    Return when each joint state of a batch was published (ns), for the answer window.

    `published`: each one's publication time (the publisher's clock), None where unknown
    (the message the executor handed over: no message info under EventsExecutor).  An
    unknown one takes its stamp plus the delay (publication - stamp) of the next one known;
    with none known after it, the stamps are returned instead (one clock for the batch).
    """
    out: List[Optional[int]] = list(published)
    delay = None
    for k in range(len(out) - 1, -1, -1):
        if out[k] is not None:
            delay = out[k] - stamps[k]
        elif delay is None:
            return list(stamps)
        else:
            out[k] = stamps[k] + delay
    return out


class PredictionThrottle:
    """
    Decides which joint states of a batch are answered: the newest, and not too often.

    `rate_hz` 0 answers every joint state of a batch published within `window_s` of its
    newest (0: the newest only); otherwise only the newest, at most one per 1 / rate_hz s
    of the receive clock.  The window is measured between the publication times of the
    batch (`publication_times`; or stamps), so a driver's clock offset does not matter.
    `skipped` counts every accepted joint state left unanswered.
    """

    def __init__(self, rate_hz: float, window_s: float = 0.0):
        if rate_hz < 0:
            raise ValueError(f'predicted_pose_rate_hz: {rate_hz} is negative')
        if not window_s >= 0:
            raise ValueError(f'answer_window: {window_s} is not a time >= 0')
        self.period_ns = int(round(1e9 / rate_hz)) if rate_hz > 0 else 0
        self.window_ns = int(round(window_s * 1e9))
        self.skipped = 0
        self._last_ns = None

    def take(self, stamps: Sequence[int], now: int) -> List[int]:
        """
        Return the indices of the accepted joint states to answer at `now`.

        `stamps`: their publication times (or stamps), ns, oldest first.
        """
        if not len(stamps):
            return []
        due = self._last_ns is None or now - self._last_ns >= self.period_ns
        if not due:
            chosen = []
        elif self.period_ns:
            chosen = [len(stamps) - 1]
        else:
            oldest = stamps[-1] - self.window_ns
            chosen = [k for k, stamp in enumerate(stamps) if stamp >= oldest]   # the newest too
        if due:
            self._last_ns = now
        self.skipped += len(stamps) - len(chosen)
        return chosen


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


class LearnRate:
    """
    Admits pairs at `rate_hz` at most, by their stamps (a token bucket; 0: every pair).

    A token accrues every 1 / rate_hz s of stamp time, up to two (so a tracker at the rate
    itself, with jitter, loses none); a pair takes one.  `thinned` counts those refused.
    """

    def __init__(self, rate_hz: float):
        if not (rate_hz >= 0 and rate_hz != float('inf')):
            raise ValueError(f'max_learn_rate_hz: {rate_hz} is not a rate >= 0')
        self.rate_hz = float(rate_hz)
        self.thinned = 0
        self._tokens = 2.0
        self._last_ns = None

    def admits(self, stamp_ns: int) -> bool:
        """Return whether the pair stamped `stamp_ns` is learned (else counted as thinned)."""
        if not self.rate_hz:
            return True
        if self._last_ns is not None:
            # A stamp older than the last (a clock jumped back) earns nothing.
            elapsed = max(0, stamp_ns - self._last_ns) / 1e9
            self._tokens = min(2.0, self._tokens + elapsed * self.rate_hz)
        self._last_ns = stamp_ns
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        self.thinned += 1
        return False
