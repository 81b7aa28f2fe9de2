"""
A stamp synchroniser for two message streams (no message_filters needed; ROS-free).

`StampSync` pairs items of stream 0 with items of stream 1 whose header stamps agree
within a tolerance: the evaluator pairs the learner's sample predictions with the
tracker's poses by equal stamps (joint states and poses are paired by time:
pairing.TimePairing).  Each stream must come with strictly increasing stamps: a repeated
stamp, a stamp older than the last accepted one or one too far in the future is refused
(`InvalidMessage`), so a stray or replayed message can never be paired.  Buffers are
bounded; items that can no longer be paired are dropped and reported, oldest first.

Clock jumps (documented in docs/RELIABILITY.md): a stamp more than `jump_ns` before the last
accepted one of its stream is not an out-of-order message but a clock that restarted (a
simulator restart, a bag replayed again, /clock reset).  That stream then enters a new
epoch: its buffered items are dropped, the other stream's buffered items of the old epoch
are dropped, and until the other stream jumps too, its (old-epoch) items are dropped on
arrival.  Pairs are only ever built from two items of the same epoch, so nothing is learned
from a pair that straddles the jump.  `jump_ns` 0 disables the rule (every backward stamp
is refused).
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
    """What one `add` produced: a pair (or None), the items dropped unpaired, a clock jump."""

    pair: Optional[Pair] = None
    dropped: List[Tuple[int, int]] = field(default_factory=list)   # (stream, stamp ns)
    clock_jump: bool = False          # this item's stamp started a new epoch of its stream


class StampSync:
    """Pair two streams by header stamp (nanoseconds) within `tolerance_ns`."""

    def __init__(self, tolerance_ns: int, max_future_ns: int, capacity: int = 100,
                 jump_ns: int = 0):
        if tolerance_ns < 0 or max_future_ns < 0 or capacity < 1 or jump_ns < 0:
            raise ValueError('tolerance, max future and jump must be >= 0, capacity >= 1')
        self.tolerance_ns = int(tolerance_ns)
        self.max_future_ns = int(max_future_ns)
        self.capacity = int(capacity)
        self.jump_ns = int(jump_ns)
        self._buffers = (deque(), deque())
        self._last: List[Optional[int]] = [None, None]
        self._epoch = [0, 0]
        self.jumps = 0              # clock jumps seen (on either stream)

    def is_jump(self, stream: int, stamp: int) -> bool:
        """Tell whether `stamp` lies more than jump_ns before the stream's last stamp."""
        last = self._last[stream]
        return self.jump_ns > 0 and last is not None and stamp < last - self.jump_ns

    def check_stamp(self, stream: int, stamp: int, now: int) -> None:
        """Refuse a stamp that repeats, goes back (less than a jump) or lies too far ahead."""
        last = self._last[stream]
        if last is not None and stamp == last:
            raise InvalidMessage('duplicate_stamp', f'stamp {stamp} ns seen before')
        if last is not None and stamp < last and not self.is_jump(stream, stamp):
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
        result = SyncResult()
        if self.is_jump(stream, stamp):
            self._epoch[stream] += 1
            self.jumps += 1
            result.clock_jump = True
            result.dropped.extend((stream, s) for s, _ in self._buffers[stream])
            self._buffers[stream].clear()
        self._last[stream] = stamp
        other = self._buffers[1 - stream]
        if self._epoch[stream] < self._epoch[1 - stream]:
            result.dropped.append((stream, stamp))      # from before the other stream's jump
            return result
        if self._epoch[stream] > self._epoch[1 - stream]:
            result.dropped.extend((1 - stream, s) for s, _ in other)   # old epoch
            other.clear()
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
