"""
Pairing of a joint_states stream with a tracker's pose stream by time.

A real robot is two devices on two rates: a driver publishing joint states (10 Hz .. 1 kHz)
and a tracker publishing end-effector poses (10 .. 500 Hz), late and often stamped on
arrival.  `TimePairing` buffers the joint states (at least `buffer` s) and, for a pose at
stamp t, interpolates the joints linearly at t - `time_offset` (positive when the tracker's
stamps lag its capture) between the two bracketing joint states, which must lie at most
`max_joint_state_gap` apart.  A pose not bracketed within `pair_timeout` of its arrival is
dropped and counted; joint states without a pose are normal traffic and never counted.

Stamp rules (those of the former ros/sync.py StampSync, kept): each stream must come with
strictly increasing stamps; a repeated stamp, one older than the last accepted one or one
more than `max_future` ahead of the clock is refused (`InvalidMessage`, nothing changes).
Clock jumps (docs/RELIABILITY.md): a stamp more than `jump` before the last accepted one of
its stream is a clock that restarted.  That stream enters a new epoch: its buffered items
are dropped, the other stream's buffered items of the old epoch are dropped, and until the
other stream jumps too its (old-epoch) items are dropped on arrival; a pair is only ever
built within one epoch.  `jump` 0 disables the rule.

Joint states that contradict the stream (an implied speed above `max_joint_speed`, rad/s,
one value or one per joint, against the last accepted state) are refused (`joint_speed`)
and never enter the buffer, so no pose is ever interpolated across one: a second publisher
on joint_states (a stray configuration among the real ones) is not learned.  The refused
states that agree with each other are kept as the rival source, and the denser source is
the robot: when the rival has `resync_states` states and more than the stream since its
current segment began (within `buffer`), the two swap (a restarted driver whose stream
moved, or the first state was the stray one).  Density, not a run of refusals, decides:
a driver that stalls for a few periods under load while a stray keeps publishing must not
hand the stream over.  After a gap longer than `max_joint_state_gap` no speed can be
implied, nor after a stall of the stream (more than `STALL_PERIODS` of its median period,
and `MIN_STALL` s): over a long interval any configuration within reach passes the speed
bound, so a stray state just after a stalled driver's last one would pass for its next.
A state continuing the rival is still refused; any other starts a new segment, and poses
up to and inside it wait until it holds `resync_states` states, so the first states after
a gap cannot be a stray that poses were already paired with.  A state
stamped inside that gap which continues the stream before it (a stalled driver catching
up; one publisher's messages arrive in order) shows the new segment was another source's:
its states become the rival and the stream goes on from before the gap.

A tracker clock far off the joints' (stamps further from the newest joint state than the
buffer) is reported by `clock_mismatch`, so the session can WARN naming it instead of only
counting dropped poses.
"""

from bisect import bisect_left
from collections import Counter, deque
from dataclasses import dataclass
from statistics import median
from typing import Deque, List, Optional, Sequence, Tuple, Union

import numpy as np

from .validation import InvalidMessage

__all__ = ['JOINTS', 'POSES', 'Pair', 'PairingConfig', 'TimePairing', 'pair_recorded']

JOINTS, POSES = 0, 1
_STREAM_NAMES = ('joint_states', 'pose')
# Poses in a row whose stamps are further than the buffer from the joints' before the skew
# counts as a clock mismatch (one such pose may be a stray).
_MISMATCH_POSES = 5
# A stream interval longer than this many median periods (and MIN_STALL s) is a stall.
STALL_PERIODS = 10
MIN_STALL = 0.02
# Stream intervals the median period is taken over.
_PERIOD_INTERVALS = 16


@dataclass(frozen=True)
class PairingConfig:
    """Parameters of `TimePairing` (durations in seconds, as the nodes declare them)."""

    time_offset: float = 0.0
    max_joint_state_gap: float = 0.2
    pair_timeout: float = 0.5
    buffer: float = 1.0
    max_future: float = 1.0
    jump: float = 0.0
    max_joint_speed: Union[float, Sequence[float]] = 10.0
    resync_states: int = 5

    def __post_init__(self):
        """Refuse values the pairing cannot work with (ValueError naming the field)."""
        for name in ('max_joint_state_gap', 'pair_timeout', 'buffer'):
            if not getattr(self, name) > 0:
                raise ValueError(f'{name} must be > 0, got {getattr(self, name)!r}')
        for name in ('max_future', 'jump'):
            if not getattr(self, name) >= 0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)!r}')
        if not np.all(np.asarray(self.max_joint_speed, dtype=float) > 0):
            raise ValueError(f'max_joint_speed must be > 0, got {self.max_joint_speed!r}')
        if self.resync_states < 1:
            raise ValueError(f'resync_states must be >= 1, got {self.resync_states!r}')


@dataclass(frozen=True)
class Pair:
    """A pose with the joints interpolated at its capture time `joint_stamp` (ns)."""

    stamp: int                  # the pose's stamp, ns
    joint_stamp: int            # stamp - time offset: where q was interpolated, ns
    q: np.ndarray
    T: np.ndarray
    velocity: np.ndarray        # rad/s, between the joint states q was interpolated from


@dataclass
class _Pose:
    stamp: int
    T: np.ndarray
    arrival: int
    epoch: int


def _ns(seconds: float) -> int:
    return int(round(seconds * 1e9))


class TimePairing:
    """Pair poses with joints interpolated at the pose's capture time (see module doc)."""

    def __init__(self, config: PairingConfig = PairingConfig()):
        self.config = config
        self.time_offset_ns = _ns(config.time_offset)
        self._gap_ns = _ns(config.max_joint_state_gap)
        self._min_stall_ns = min(_ns(MIN_STALL), self._gap_ns)
        self._timeout_ns = _ns(config.pair_timeout)
        self._buffer_ns = _ns(config.buffer)
        self._future_ns = _ns(config.max_future)
        self._jump_ns = _ns(config.jump)
        self._speed = np.asarray(config.max_joint_speed, dtype=float)
        self._stamps: List[int] = []
        self._q: List[np.ndarray] = []
        self._pending: Deque[_Pose] = deque()
        # A second source's states, like the stream's: stamps and joints side by side.
        self._rival_stamps: List[int] = []
        self._rival_q: List[np.ndarray] = []
        # Stamps of rival states with a state of the stream accepted since the one before:
        # two sources publishing at once, not a stream that jumped and resumes.
        self._interleaved: List[int] = []
        self._accepted_since_rival = False
        self._segment: Optional[int] = None   # first stamp since the stream's last gap
        self._young: Optional[int] = None     # the same, while poses there must wait
        self._earlier: Optional[int] = None   # the first stamp of the segment before it
        # First stamps of the segments in the buffer: no pose is interpolated up to one.
        self._starts: List[int] = []
        self._last: List[Optional[int]] = [None, None]
        self._epoch = [0, 0]
        self._mismatched = 0
        self.skew_ns: Optional[int] = None
        self.refused: Counter = Counter()     # messages refused (InvalidMessage), by reason
        self.dropped: Counter = Counter()     # poses accepted but never paired, by reason
        self.pairs = 0
        self.jumps = 0
        self.resyncs = 0

    # -- stamp rules ----------------------------------------------------------------------

    def _is_jump(self, stream: int, stamp: int) -> bool:
        last = self._last[stream]
        return self._jump_ns > 0 and last is not None and stamp < last - self._jump_ns

    def _refuse(self, reason: str, detail: str) -> None:
        self.refused[reason] += 1
        raise InvalidMessage(reason, detail)

    def _check_stamp(self, stream: int, stamp: int, now_ns: int) -> None:
        last = self._last[stream]
        if last is not None and stamp == last:
            self._refuse('duplicate_stamp', f'{_STREAM_NAMES[stream]} stamp {stamp} ns seen '
                         'before')
        if last is not None and stamp < last and not self._is_jump(stream, stamp):
            self._refuse('stamp_out_of_order', f'{_STREAM_NAMES[stream]} stamp {stamp} ns is '
                         f'{(last - stamp) / 1e6:.3f} ms before the last accepted one')
        if stamp > now_ns + self._future_ns:
            self._refuse('future_stamp', f'{_STREAM_NAMES[stream]} stamp '
                         f'{(stamp - now_ns) / 1e9:.3f} s in the future')

    def _enter(self, stream: int, stamp: int) -> bool:
        """Apply the epoch rule to an accepted stamp; False when the item must be dropped."""
        if self._is_jump(stream, stamp):
            self._epoch[stream] += 1
            self.jumps += 1
            if stream == JOINTS:
                self._clear_joints()
            else:
                self._drop_pending('clock_jump')
        self._last[stream] = stamp
        if self._epoch[stream] < self._epoch[1 - stream]:
            return False               # from before the other stream's jump
        if self._epoch[stream] > self._epoch[1 - stream]:
            if stream == JOINTS:
                self._drop_pending('clock_jump')
            else:
                self._clear_joints()
        return True

    # -- joint states ---------------------------------------------------------------------

    def _clear_joints(self) -> None:
        self._stamps.clear()
        self._q.clear()
        self._rival_stamps.clear()
        self._rival_q.clear()
        self._interleaved.clear()
        self._segment = self._young = self._earlier = None
        self._starts.clear()

    def _stall_ns(self) -> int:
        """Return the longest interval that continues the stream (a stall beyond it)."""
        recent = self._stamps[-_PERIOD_INTERVALS - 1:]
        if len(recent) <= _PERIOD_INTERVALS:
            return self._gap_ns
        period = median(b - a for a, b in zip(recent, recent[1:]))
        return min(self._gap_ns, max(self._min_stall_ns, STALL_PERIODS * period))

    def _speeds(self, stamp_a: int, q_a: np.ndarray, stamp_b: int, q_b: np.ndarray,
                limit_ns: int):
        """Return the joint speeds implied between two states, None when too far apart."""
        if stamp_b - stamp_a > limit_ns:
            return None
        return np.abs(q_b - q_a) / ((stamp_b - stamp_a) / 1e9)

    def _agrees(self, stamp_a: int, q_a: np.ndarray, stamp_b: int, q_b: np.ndarray,
                limit_ns: int) -> bool:
        speed = self._speeds(stamp_a, q_a, stamp_b, q_b, limit_ns)
        return speed is not None and not np.any(speed > self._speed)

    def _count_since(self, stamps: List[int], since: int) -> int:
        return len(stamps) - bisect_left(stamps, since)

    def _check_speed(self, stamp: int, q: np.ndarray) -> None:
        """Refuse a state of a second source; swap the sources when that one is denser."""
        if not self._stamps:
            return
        # No stall is shorter than _min_stall_ns: most states need no median of the periods.
        last = self._stamps[-1]
        stall_ns = self._min_stall_ns if stamp - last <= self._min_stall_ns else self._stall_ns()
        speed = self._speeds(last, self._q[-1], stamp, q, stall_ns)
        if speed is not None and not np.any(speed > self._speed):
            return
        # The rival's own rate is unknown: only a gap ends its continuity.
        rival = bool(self._rival_stamps) and self._agrees(
            self._rival_stamps[-1], self._rival_q[-1], stamp, q, self._gap_ns)
        if speed is None and not rival:
            self._earlier = self._segment
            self._segment = self._young = stamp     # after a gap: a new segment
            self._starts.append(stamp)
            return
        if not rival:
            self._rival_stamps.clear()
            self._rival_q.clear()
        self._rival_stamps.append(stamp)
        self._rival_q.append(q)
        if self._accepted_since_rival:
            self._interleaved.append(stamp)
        self._accepted_since_rival = False
        oldest = stamp - self._buffer_ns
        del self._interleaved[:bisect_left(self._interleaved, oldest)]
        old = bisect_left(self._rival_stamps, oldest)
        del self._rival_stamps[:old]
        del self._rival_q[:old]
        since = max(self._segment, oldest)
        n_rival = self._count_since(self._rival_stamps, since)
        if n_rival >= self.config.resync_states and n_rival > self._count_since(self._stamps,
                                                                                since):
            stamps, qs = self._rival_stamps[:-1], self._rival_q[:-1]
            self._clear_joints()
            self.resyncs += 1
            self._segment = stamps[0] if stamps else stamp
            self._stamps.extend(stamps)
            self._q.extend(qs)
            return
        if speed is None:
            self._refuse('joint_speed', f'joint state at {stamp} ns continues a second '
                         'source of joint states after a gap or stall in the stream')
        self._refuse('joint_speed', f'joint state at {stamp} ns implies joint speeds '
                     f'{np.round(speed, 3).tolist()} rad/s against the previous one, '
                     f'above {self._speed.tolist()}')

    def _fill_the_gap(self, stamp: int, q: np.ndarray) -> None:
        """
        Demote the segment begun after the last gap when this state continues the one before.

        A state stamped inside that gap that agrees with the last state before it is the
        stream catching up (a stalled driver's burst), so the segment after the gap came
        from a second source: its states become the rival, and this state is in order.
        """
        if self._earlier is None or not self._stamps or stamp >= self._stamps[-1]:
            return
        i = bisect_left(self._stamps, self._segment)
        if i == 0 or not (self._stamps[i - 1] < stamp < self._segment
                          and self._agrees(self._stamps[i - 1], self._q[i - 1], stamp, q,
                                           self._stall_ns())):
            return
        self._rival_stamps, self._rival_q = self._stamps[i:], self._q[i:]
        del self._stamps[i:]
        del self._q[i:]
        self._last[JOINTS] = self._stamps[-1]
        del self._starts[bisect_left(self._starts, self._segment):]
        self._segment, self._young, self._earlier = self._earlier, None, None
        self.resyncs += 1

    def add_joint_state(self, stamp_ns: int, q: np.ndarray, now_ns: int) -> List[Pair]:
        """
        Take a joint state (the node's joints, in its order); return the pairs it completes.

        Raises InvalidMessage when refused; a refused state changes nothing but the counters
        and, when it is another source's, the record of that source.
        """
        q = np.asarray(q, dtype=float)
        self._fill_the_gap(stamp_ns, q)
        self._check_stamp(JOINTS, stamp_ns, now_ns)
        if not self._is_jump(JOINTS, stamp_ns):
            self._check_speed(stamp_ns, q)
        if not self._enter(JOINTS, stamp_ns):
            self.expire(now_ns)
            return []
        self._stamps.append(stamp_ns)
        self._q.append(q)
        self._accepted_since_rival = True
        if self._segment is None:
            self._segment = stamp_ns
        # Keep `buffer` s behind the newest state (and the one before it, for bracketing).
        keep_from = bisect_left(self._stamps, stamp_ns - self._buffer_ns) - 1
        if keep_from > 0:
            del self._stamps[:keep_from]
            del self._q[:keep_from]
            del self._starts[:bisect_left(self._starts, self._stamps[0])]
        return self._release(now_ns)

    # -- poses ----------------------------------------------------------------------------

    def add_pose(self, stamp_ns: int, T: np.ndarray, now_ns: int) -> List[Pair]:
        """
        Take a tracker pose; return the pairs now complete (this pose's, if bracketed).

        Raises InvalidMessage (and changes nothing but the counters) when refused.
        """
        self._note_skew(stamp_ns)
        self._check_stamp(POSES, stamp_ns, now_ns)
        if self._enter(POSES, stamp_ns):
            self._pending.append(_Pose(stamp_ns, np.asarray(T, dtype=float), now_ns,
                                       self._epoch[POSES]))
        return self._release(now_ns)

    def _note_skew(self, stamp_ns: int) -> None:
        if not self._stamps:
            return
        self.skew_ns = stamp_ns - self.time_offset_ns - self._stamps[-1]
        if abs(self.skew_ns) > self._buffer_ns:
            self._mismatched += 1
        else:
            self._mismatched = 0

    @property
    def second_source(self) -> int:
        """
        Return how many states of another source came between the stream's within `buffer`.

        0 unless they are at least `resync_states`.  Only refused states that agree with
        each other and alternate with accepted ones count: a stray state now and then is a
        glitch, and a run of refusals with nothing accepted in between is the stream itself
        jumping (an encoder re-zeroed: accepted again once the implied speed is plausible).
        """
        if not self._interleaved or not self._stamps:
            return 0
        newest = max(self._stamps[-1], self._interleaved[-1])
        n = self._count_since(self._interleaved, newest - self._buffer_ns)
        return n if n >= self.config.resync_states else 0

    @property
    def clock_mismatch(self) -> Optional[float]:
        """Return how far (s) the tracker's stamps lie from the joints' when beyond the buffer."""
        if self._mismatched >= _MISMATCH_POSES and self.skew_ns is not None:
            return self.skew_ns / 1e9
        return None

    def _resolve(self, pose: _Pose) -> Optional[Union[Pair, str]]:
        """Return the pair of a pose, a drop reason, or None while it must wait."""
        if not self._stamps:
            return None
        t = pose.stamp - self.time_offset_ns
        if t > self._stamps[-1]:
            return None
        if t < self._stamps[0]:
            return 'before_joint_states'
        i = bisect_left(self._stamps, t)
        # A pose up to a young segment's first state would be interpolated toward it.
        if self._young is not None and self._stamps[i] >= self._young:
            if self._count_since(self._stamps, self._young) < self.config.resync_states:
                return None            # too young to tell from a second source's states
            self._young = None
        if self._stamps[i] == t:
            q = self._q[i]
            # The velocity over the interval before it (after it for the first state).
            a = max(i - 1, 0)
            b = min(a + 1, len(self._stamps) - 1)
        else:
            a, b = i - 1, i
            if self._stamps[b] - self._stamps[a] > self._gap_ns or self._starts_segment(b):
                return 'joint_state_gap'
            w = (t - self._stamps[a]) / (self._stamps[b] - self._stamps[a])
            q = (1.0 - w) * self._q[a] + w * self._q[b]
        span = self._stamps[b] - self._stamps[a]
        velocity = (np.zeros_like(q) if a == b or span > self._gap_ns or self._starts_segment(b)
                    else (self._q[b] - self._q[a]) / (span * 1e-9))
        return Pair(pose.stamp, t, q, pose.T, velocity)

    def _starts_segment(self, i: int) -> bool:
        """Tell whether state i is the first of a segment (nothing before it continues to it)."""
        k = bisect_left(self._starts, self._stamps[i])
        return k < len(self._starts) and self._starts[k] == self._stamps[i]

    def _release(self, now_ns: int) -> List[Pair]:
        pairs = []
        while self._pending:
            result = self._resolve(self._pending[0])
            if result is None:
                break
            self._pending.popleft()
            if isinstance(result, Pair):
                pairs.append(result)
            else:
                self.dropped[result] += 1
        self.pairs += len(pairs)
        self.expire(now_ns)
        return pairs

    def expire(self, now_ns: int) -> None:
        """Drop the poses waiting longer than pair_timeout (call it when no message comes)."""
        while self._pending and now_ns - self._pending[0].arrival > self._timeout_ns:
            self._pending.popleft()
            self.dropped['pair_timeout'] += 1

    def _drop_pending(self, reason: str) -> None:
        self.dropped[reason] += len(self._pending)
        self._pending.clear()

    @property
    def pending(self) -> int:
        """Return the number of poses waiting for a later joint state."""
        return len(self._pending)

    def clear(self) -> None:
        """Forget buffered joint states and waiting poses (stamp order is kept)."""
        self._clear_joints()
        self._pending.clear()


def pair_recorded(joint_stamps: Sequence[int], q: np.ndarray, pose_stamps: Sequence[int],
                  T: np.ndarray, config: PairingConfig = PairingConfig()
                  ) -> Tuple[List[Pair], TimePairing]:
    """
    Pair recorded streams (a bag): joint states (N,), (N, n) and poses (M,), (M, 4, 4).

    Messages are replayed in stamp order (joint states first on equal stamps) as if each
    arrived at its stamp, so pair_timeout never drops a pose a later joint state brackets.
    Refused messages are counted in the returned pairing's `refused`, not raised.
    """
    events = sorted([(int(s), JOINTS, i) for i, s in enumerate(joint_stamps)]
                    + [(int(s), POSES, i) for i, s in enumerate(pose_stamps)])
    pairing = TimePairing(config)
    pairs: List[Pair] = []
    for stamp, stream, i in events:
        try:
            if stream == JOINTS:
                pairs.extend(pairing.add_joint_state(stamp, q[i], stamp))
            else:
                pairs.extend(pairing.add_pose(stamp, T[i], stamp))
        except InvalidMessage:
            continue
    return pairs, pairing
