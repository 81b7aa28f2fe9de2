"""
fk queries read from and answers written to CDR bytes with NumPy, not message objects.

The evaluator asks the learner for its 1000-configuration test set every second.  Through
message objects that costs the learner ~15 ms on its only thread (deserialising 1000
JointTrajectoryPoint objects ~6 ms, reading them ~2.5 ms, 1000 Pose objects ~4 ms,
serialising them ~2 ms, the FK itself ~1 ms), during which 1 kHz joint states wait: that
pause was the p99 latency of the answers.  A query as the protocol's clients send it (one
point per configuration, positions only) is a fixed layout after its names, so its
positions are one strided view of the bytes; the answer, a PoseArray, is a header and N x 7
doubles.  Both layouts are checked against rclpy's own serialisation when `FkCdr` is built;
a query in another layout (velocities given, say) or a mismatch with rclpy goes through the
message path instead (`FkCdr.parse` returns None).  XCDR1 little endian; offsets below are
in the payload, after the 4-byte encapsulation.

The evaluator's side is the same the other way round, each second: its query is the same
test set with a new stamp (serialised once, restamped: `restamped`), and its two answers
are read as N x 7 doubles (`read_answer`).  Through message objects that was ~30 ms of CPU
a second per evaluator (building the query 4.4 ms, serialising it for two publishers 4.3,
deserialising two answers 18 and converting them 3.1; benchmarks/evaluator_cost.py).
"""

import struct
from typing import List, Optional, Tuple

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseArray
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory

from .cdr import (align, CDR_LE, read_message, read_stamp_ns, read_string, read_strings,
                  STAMP, U32)
from ..calibration.fields import pose_arrays, stamp_ns
from ..core.se3 import pose_from_matrix

__all__ = ['Answer', 'FkCdr', 'ParsedQuery', 'restamped']

# (stamp sec, stamp nanosec), joint names, positions (N, len(names)).
ParsedQuery = Tuple[Tuple[int, int], List[str], np.ndarray]
# stamp ns, positions (N, 3), quaternions (N, 4: x y z w).
Answer = Tuple[int, np.ndarray, np.ndarray]


def _padding_before_values(start):
    """Return the padding before a point's positions (start: of its length field)."""
    return (-(start + 4)) % 8


def _column(payload: memoryview, offsets: np.ndarray, dtype: str, width: int) -> np.ndarray:
    """Return the `width` values of `dtype` at each byte offset, (len(offsets), width)."""
    raw = np.frombuffer(payload, dtype=np.uint8)
    size = np.dtype(dtype).itemsize
    index = offsets[:, None] + size * np.arange(width)[None, :]
    picked = raw[index[..., None] + np.arange(size)]
    return picked.reshape(len(offsets), width * size).view(dtype).reshape(len(offsets), width)


def restamped(data: bytes, stamp: Tuple[int, int]) -> bytes:
    """
    Return the CDR bytes of a message whose header leads it, with the stamp (sec, nanosec).

    The header's stamp is the payload's first 8 bytes (JointTrajectory, PoseArray, ...);
    `data` must be little endian (CDR_LE), as rclpy serialises here.
    """
    out = bytearray(data)
    STAMP.pack_into(out, 4, *stamp)
    return bytes(out)


class FkCdr:
    """Read fk queries (JointTrajectory) and write answers (PoseArray in `frame_id`)."""

    def __init__(self, frame_id: str):
        frame = frame_id.encode('utf-8') + b'\x00'
        self._frame = frame
        # Answer: stamp 0-7, frame length 8, frame at 12, pose count (4-aligned), poses
        # (8-aligned).
        count_at = align(12 + len(frame), 4)
        poses_at = align(count_at + 4, 8)
        self._header = struct.Struct(f'<4siII{len(frame)}s{count_at - 12 - len(frame)}xI'
                                     f'{poses_at - count_at - 4}x')
        # The answer's padding, in its bytes (after the encapsulation: +4).
        self._padding = [slice(16 + len(frame), 4 + count_at),
                         slice(8 + count_at, 4 + poses_at)]
        self.verified = self._agrees_with_rclpy(frame_id)

    def parse(self, data: bytes) -> Optional[ParsedQuery]:
        """
        Return the stamp, names and positions of a query, or None if not in the fast layout.

        Raises ValueError (struct.error) for bytes too short for what they announce.
        """
        if not self.verified or data[:4] != CDR_LE:
            return None
        payload = memoryview(data)[4:]
        stamp = STAMP.unpack_from(payload, 0)
        _, offset = read_string(payload, 8)                     # header.frame_id
        names, offset = read_strings(payload, offset)
        count = len(names)
        offset = align(offset, 4)
        (points,) = U32.unpack_from(payload, offset)
        offset += 4
        if points == 0:
            return stamp, names, np.empty((0, count))
        starts = self._point_starts(offset, points, count)
        # The buffer may run on past the last point (rclpy's serialize_message pads it).
        if starts is None or starts[-1] + self._point_size(starts[-1], count) > len(payload):
            return None
        lengths = _column(payload, starts, '<u4', 1)[:, 0]
        values_at = starts + 4 + _padding_before_values(starts)
        ends = values_at + 8 * count
        empty = _column(payload, ends, '<u4', 3)              # velocities, accel., effort
        if np.any(lengths != count) or np.any(empty != 0):
            return None
        return stamp, names, _column(payload, values_at, '<f8', count)

    @staticmethod
    def _point_size(start: int, joints: int) -> int:
        # length, padding, positions, three empty sequences, time_from_start.
        return 4 + _padding_before_values(start) + 8 * joints + 12 + 8

    def _point_starts(self, offset: int, points: int, joints: int) -> Optional[np.ndarray]:
        """Offsets of the points: the first, then the others at one stride (or None)."""
        first = self._point_size(offset, joints)
        if points == 1:
            return np.array([offset])
        second = offset + first
        stride = self._point_size(second, joints)
        if self._point_size(second + stride, joints) != stride:
            return None
        return np.concatenate([[offset], second + stride * np.arange(points - 1)])

    def answer(self, stamp: Tuple[int, int], T: np.ndarray) -> bytes:
        """Return the PoseArray of the poses T (N, 4, 4), stamped `stamp`, as CDR bytes."""
        position, quaternion = pose_from_matrix(np.asarray(T, dtype=float).reshape(-1, 4, 4))
        poses = np.ascontiguousarray(np.concatenate([position, quaternion], axis=1), '<f8')
        return self._header.pack(CDR_LE, stamp[0], stamp[1], len(self._frame), self._frame,
                                 len(poses)) + poses.tobytes()

    def read_answer(self, data: bytes) -> Answer:
        """
        Return the stamp (ns), positions (N, 3) and quaternions (N, 4) of an answer.

        Its frame may be any.  Bytes not verified or not little endian go through the
        message; InvalidMessage (`malformed`) for bytes that cannot be read.
        """
        return read_message(data, self.verified, self._read_answer_bytes, PoseArray,
                            lambda msg: (stamp_ns(msg.header.stamp), *pose_arrays(msg.poses)))

    @staticmethod
    def _read_answer_bytes(payload: memoryview) -> Answer:
        _, offset = read_string(payload, 8)                     # header.frame_id
        offset = align(offset, 4)
        (count,) = U32.unpack_from(payload, offset)
        offset = align(offset + 4, 8)
        if offset + 56 * count > len(payload):
            raise struct.error(f'{count} poses at {offset} run past the {len(payload)} bytes')
        values = np.frombuffer(payload, '<f8', 7 * count, offset).reshape(count, 7)
        return read_stamp_ns(payload), values[:, :3], values[:, 3:]

    def _agrees_with_rclpy(self, frame_id: str) -> bool:
        """Return True when rclpy serialises queries and answers as read and written here."""
        from .fk_query import answer_msg, query_msg        # the message path, for checking
        stamp = (1_700_000_000, 123_456_789)
        q = np.array([[0.25, -1.5, 3.0, 4.5], [1e-3, 2.0, -0.75, 0.0], [7.0, 8.0, 9.0, 1.0]])
        self.verified = True
        for names in (['joint_a', 'j2', 'the_third_joint'], ['a', 'b', 'c', 'd']):
            for rows in (q[:1, :len(names)], q[:, :len(names)]):
                query = query_msg(names, rows, Time(sec=stamp[0], nanosec=stamp[1]))
                data = serialize_message(query)
                parsed = self.parse(data)
                if (parsed is None or parsed[0] != stamp or parsed[1] != names
                        or not np.array_equal(parsed[2], rows)):
                    return False
                again = deserialize_message(restamped(data, (7, 8)), JointTrajectory)
                if (again.header.stamp.sec, again.header.stamp.nanosec) != (7, 8):
                    return False
        T = np.broadcast_to(np.eye(4), (3, 4, 4)).copy()
        T[:, :3, 3] = q[:, :3]
        T[1, :3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
        mine = bytearray(self.answer(stamp, T))
        theirs = bytearray(serialize_message(answer_msg(query, T, frame_id)))
        _, positions, quaternions = self._read_answer_bytes(memoryview(bytes(theirs))[4:])
        written = np.frombuffer(bytes(mine[-56 * len(T):]), '<f8').reshape(len(T), 7)
        if (len(mine) != len(theirs) or not np.array_equal(positions, written[:, :3])
                or not np.array_equal(quaternions, written[:, 3:])):
            return False
        # rclpy leaves the alignment padding uninitialised: only the values must agree.
        for padding in self._padding:
            mine[padding] = theirs[padding]
        return mine == theirs
