"""
A stamp synchroniser for two message streams (no message_filters needed).

`StampSync` pairs items of stream 0 (e.g. joint states) with items of stream 1 (e.g.
end-effector poses) whose header stamps agree within a tolerance.  Each stream must come
with strictly increasing stamps: a repeated stamp, a stamp older than the last accepted one
or one too far in the future is refused (`InvalidMessage`), so a stray or replayed message
can never be paired.  Buffers are bounded; items that can no longer be paired are dropped
and reported, oldest first.
"""

from collections import deque
from dataclasses import dataclass, field
from typing import Any, List, Optional, Tuple

from .validation import InvalidMessage

__all__ = ['Pair', 'StampSync', 'SyncResult']


@dataclass
class Pair:
    """Two items whose stamps matched; `stamp` is the stream-0 stamp (ns)."""

    stamp: int
    first: Any
    second: Any


@dataclass
class SyncResult:
    """What one `add` produced: a pair (or None) and the items dropped unpaired."""

    pair: Optional[Pair] = None
    dropped: List[Tuple[int, int]] = field(default_factory=list)   # (stream, stamp ns)


class StampSync:
    """Pair two streams by header stamp (nanoseconds) within `tolerance_ns`."""

    def __init__(self, tolerance_ns: int, max_future_ns: int, capacity: int = 100):
        if tolerance_ns < 0 or max_future_ns < 0 or capacity < 1:
            raise ValueError('tolerance and max future must be >= 0, capacity >= 1')
        self.tolerance_ns = int(tolerance_ns)
        self.max_future_ns = int(max_future_ns)
        self.capacity = int(capacity)
        self._buffers = (deque(), deque())
        self._last: List[Optional[int]] = [None, None]

    def check_stamp(self, stream: int, stamp: int, now: int) -> None:
        """Refuse a stamp that repeats, goes back or lies more than max_future_ns ahead."""
        last = self._last[stream]
        if last is not None and stamp == last:
            raise InvalidMessage('duplicate_stamp', f'stamp {stamp} ns seen before')
        if last is not None and stamp < last:
            raise InvalidMessage('stamp_out_of_order',
                                 f'stamp {stamp} ns is {(last - stamp) / 1e6:.3f} ms before '
                                 'the last accepted one')
        if stamp > now + self.max_future_ns:
            raise InvalidMessage('future_stamp',
                                 f'stamp {(stamp - now) / 1e9:.3f} s in the future')

    def add(self, stream: int, stamp: int, item: Any, now: int) -> SyncResult:
        """
        Add an item with its stamp; returns the pair it completes, if any.

        Raises InvalidMessage (and changes nothing) when the stamp is refused.
        """
        self.check_stamp(stream, stamp, now)
        self._last[stream] = stamp
        result = SyncResult()
        other = self._buffers[1 - stream]
        # Items of the other stream older than stamp - tolerance can never be paired now:
        # this stream only moves forward.
        while other and other[0][0] < stamp - self.tolerance_ns:
            result.dropped.append((1 - stream, other.popleft()[0]))
        if other and abs(other[0][0] - stamp) <= self.tolerance_ns:
            other_stamp, other_item = other.popleft()
            if stream == 0:
                result.pair = Pair(stamp, item, other_item)
            else:
                result.pair = Pair(other_stamp, other_item, item)
            return result
        own = self._buffers[stream]
        own.append((stamp, item))
        if len(own) > self.capacity:
            result.dropped.append((stream, own.popleft()[0]))
        return result

    def pending(self, stream: int) -> int:
        """Items of `stream` waiting for a partner."""
        return len(self._buffers[stream])

    def clear(self) -> None:
        """Forget buffered items (stamp order is kept)."""
        for buffer in self._buffers:
            buffer.clear()
