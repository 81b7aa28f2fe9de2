"""
A PoseStamped written straight to its CDR bytes: the learner's answers without a message.

Every joint state is answered with a PoseStamped.  Building one in Python (PoseStamped,
Header, Time, Pose, Point, Quaternion objects, each field set through a checking property)
and letting `publish` convert it field by field into its C struct costs more than the
prediction itself (45 us + 48 us per answer measured, docs/RATES.md).  `Publisher.publish`
also takes serialized bytes as they are; a PoseStamped is a fixed layout once its frame_id
is known (XCDR1, little endian: encapsulation, stamp, frame_id, padding, 7 doubles), so
`PoseStampedCdr` packs it with one `struct.pack`.  The layout is checked against rclpy's
own `serialize_message` when the encoder is built: where the middleware serialises
otherwise, `encode` builds the message instead (same topic, same type, only slower).
"""

import struct
from typing import Sequence, Union

from geometry_msgs.msg import PoseStamped
import numpy as np
from rclpy.serialization import serialize_message

from .cdr import CDR_LE
from .conversions import pose_stamped
from ..core.se3 import quaternion_of_rows

__all__ = ['PoseStampedCdr']


class PoseStampedCdr:
    """Encode (stamp, 4x4 transform) as a PoseStamped in one frame, as CDR bytes."""

    def __init__(self, frame_id: str):
        self.frame_id = frame_id
        frame = frame_id.encode('utf-8') + b'\x00'
        # Payload offsets (after the encapsulation): stamp 0-7, string length 8, string at
        # 12; the doubles are aligned to 8 within the payload.
        pad = -(12 + len(frame)) % 8
        self._struct = struct.Struct(f'<4siII{len(frame)}s{pad}x7d')
        self._frame = frame
        self._padding = slice(16 + len(frame), 16 + len(frame) + pad)
        self.verified = self._agrees_with_rclpy()

    def _pack(self, stamp_ns: int, values: Sequence[float]) -> bytes:
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        return self._struct.pack(CDR_LE, sec, nanosec, len(self._frame), self._frame, *values)

    def _agrees_with_rclpy(self) -> bool:
        """Return True when this layout is what rclpy serialises (padding bytes aside)."""
        T = np.array([[0.0, -1.0, 0.0, 0.25], [1.0, 0.0, 0.0, -1.5], [0.0, 0.0, 1.0, 3.0],
                      [0.0, 0.0, 0.0, 1.0]])
        stamp = 1_700_000_000_123_456_789
        try:
            mine = bytearray(self._pack(stamp, _pose_values(T)))
        except struct.error:
            return False
        theirs = bytearray(serialize_message(pose_stamped(T, stamp, self.frame_id)))
        if len(mine) != len(theirs):
            return False
        # rclpy leaves the alignment padding uninitialised: only the values must agree.
        mine[self._padding] = theirs[self._padding]
        return mine == theirs

    def encode(self, stamp_ns: int, T: np.ndarray) -> Union[bytes, PoseStamped]:
        """Return the pose T (4, 4) stamped `stamp_ns` as CDR bytes (a message if unverified)."""
        if not self.verified:
            return pose_stamped(T, stamp_ns, self.frame_id)
        return self._pack(stamp_ns, _pose_values(T))


def _pose_values(T: np.ndarray) -> tuple:
    """Return position and quaternion (x, y, z, qx, qy, qz, qw) of T (4, 4) as floats."""
    rows = T.tolist()
    return (rows[0][3], rows[1][3], rows[2][3]) + quaternion_of_rows(rows)
