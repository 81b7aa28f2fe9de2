"""
joint_states read from their CDR bytes: stamp, names and positions without a message object.

At 1 kHz the learner took a JointState as a message object: rclpy builds its header, a list
of name strings and three arrays (~20 us in the stream, more with a gripper's joints),
then the names were compared with the last ones to map the positions (~18 us).  The bytes
hold the same in a fixed order: stamp, frame_id, the names, then the positions (doubles,
8-aligned).  A driver sends the same names in every message, so the bytes of the name
block are compared with the last message's and decoded only when they differ; the
positions are one view of the bytes.  The reading is checked against rclpy's own
`serialize_message` when the reader is built; where the middleware serialises otherwise,
or for a big-endian message, `read` goes through the message (same result, only slower).
"""

import struct
from typing import List, Sequence, Tuple

import numpy as np
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from .cdr import align, CDR_LE, read_message, read_stamp_ns, read_strings, U32
from ..calibration.fields import stamp_ns

__all__ = ['JointStateCdr', 'ReadJointState']

# (stamp ns, joint names, positions).
ReadJointState = Tuple[int, Sequence[str], np.ndarray]


class JointStateCdr:
    """Read the stamp, names and positions of sensor_msgs/JointState CDR bytes."""

    def __init__(self):
        self._block = b''                 # the last name block's bytes (count, strings)
        self._names: List[str] = []
        self.verified = self._agrees_with_rclpy()

    def read(self, data: bytes) -> ReadJointState:
        """Return (stamp ns, names, positions); InvalidMessage (`malformed`) if unreadable."""
        return read_message(data, self.verified, self._read_bytes, JointState,
                            lambda msg: (stamp_ns(msg.header.stamp), msg.name,
                                         np.asarray(msg.position)))

    def _read_bytes(self, payload: memoryview) -> ReadJointState:
        (frame_length,) = U32.unpack_from(payload, 8)
        start = align(12 + frame_length, 4)                 # after header.frame_id
        block = self._block
        known = bool(block) and payload[start:start + len(block)] == block
        names, end = (self._names, start + len(block)) if known else \
            read_strings(payload, start)
        offset = align(end, 4)
        (count,) = U32.unpack_from(payload, offset)
        positions = np.frombuffer(payload, '<f8', count, align(offset + 4, 8))
        if not known:                     # kept only once the whole message was read
            self._names, self._block = names, bytes(payload[start:end])
        return read_stamp_ns(payload), names, positions

    def _agrees_with_rclpy(self) -> bool:
        """Return True when rclpy's bytes read here as the message they came from."""
        samples = [JointState(name=['a', 'joint_2', 'finger_joint_left'],
                              position=[0.5, -1.25, 0.02], velocity=[1.0, 2.0, 3.0]),
                   JointState(name=['j'], position=[3.0]), JointState()]
        samples[0].header.frame_id = 'base'
        samples[0].header.stamp.sec, samples[0].header.stamp.nanosec = 1_700_000_000, 123
        for msg in samples:
            data = serialize_message(msg)
            if data[:4] != CDR_LE:
                return False
            try:
                stamp, names, positions = self._read_bytes(memoryview(data)[4:])
            except (struct.error, ValueError):
                return False
            if (stamp != stamp_ns(msg.header.stamp) or list(names) != list(msg.name)
                    or positions.tolist() != list(msg.position)):
                return False
        self._block, self._names = b'', []
        return True
