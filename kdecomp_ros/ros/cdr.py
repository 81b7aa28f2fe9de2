"""
The few XCDR1 primitives the byte-level message paths share (ros/*_cdr.py).

Plain CDR, little endian, as rmw_fastrtps writes it: a 4-byte encapsulation, then the
payload, in which every value is aligned to its size (offsets below are in the payload).
"""

import struct
from typing import Any, Callable, List, Tuple, TypeVar

from rclpy.serialization import deserialize_message

from ..calibration.validation import InvalidMessage

__all__ = ['align', 'CDR_LE', 'read_message', 'read_stamp_ns', 'read_string', 'read_strings',
           'STAMP', 'U32']

T = TypeVar('T')

CDR_LE = b'\x00\x01\x00\x00'          # encapsulation: plain CDR, little endian
U32 = struct.Struct('<I')
STAMP = struct.Struct('<iI')          # builtin_interfaces/Time: sec, nanosec


def align(offset: int, size: int) -> int:
    """Return `offset` rounded up to a multiple of `size`."""
    return offset + (-offset % size)


def read_stamp_ns(payload: memoryview) -> int:
    """Return the header stamp that leads a payload as integer ns (fields.stamp_ns's value)."""
    sec, nanosec = STAMP.unpack_from(payload, 0)
    return sec * 1_000_000_000 + nanosec


def read_string(payload: memoryview, offset: int) -> Tuple[str, int]:
    """
    Return the CDR string at `offset` (4-aligned first) and the offset after it.

    Raises struct.error for a string that runs past the bytes (a message cut short).
    """
    offset = align(offset, 4)
    (length,) = U32.unpack_from(payload, offset)
    start = offset + 4
    if start + length > len(payload):
        raise struct.error(f'a string of {length} bytes at {start} runs past the '
                           f'{len(payload)} bytes')
    return bytes(payload[start:start + length - 1]).decode('utf-8'), start + length


def read_strings(payload: memoryview, offset: int) -> Tuple[List[str], int]:
    """Return the CDR sequence of strings at `offset` (4-aligned first) and the offset after."""
    offset = align(offset, 4)
    (count,) = U32.unpack_from(payload, offset)
    offset += 4
    strings = []
    for _ in range(count):
        string, offset = read_string(payload, offset)
        strings.append(string)
    return strings, offset


def read_message(data: bytes, verified: bool, from_bytes: Callable[[memoryview], T],
                 msgtype: type, from_message: Callable[[Any], T]) -> T:
    """
    Read serialised `data` from its payload's bytes, or through a `msgtype` message.

    `from_bytes(payload)` when the reader is `verified` against rclpy and the data little
    endian; else `from_message(deserialised message)`.  Bytes that cannot be read either way
    (cut short, say) raise InvalidMessage `malformed`: counted, never learned from.
    """
    try:
        if verified and data[:4] == CDR_LE:
            return from_bytes(memoryview(data)[4:])
        msg = deserialize_message(data, msgtype)
    except (struct.error, ValueError, UnicodeDecodeError, RuntimeError) as exc:
        raise InvalidMessage('malformed',
                             f'unreadable {msgtype.__name__} bytes: {exc}') from None
    return from_message(msg)
