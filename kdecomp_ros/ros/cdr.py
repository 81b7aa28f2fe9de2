"""
The few XCDR1 primitives the byte-level message paths share (ros/*_cdr.py).

Plain CDR, little endian, as rmw_fastrtps writes it: a 4-byte encapsulation, then the
payload, in which every value is aligned to its size (offsets below are in the payload).
"""

import struct
from typing import List, Tuple

__all__ = ['align', 'CDR_LE', 'read_string', 'read_strings', 'STAMP', 'U32']

CDR_LE = b'\x00\x01\x00\x00'          # encapsulation: plain CDR, little endian
U32 = struct.Struct('<I')
STAMP = struct.Struct('<iI')          # builtin_interfaces/Time: sec, nanosec


def align(offset: int, size: int) -> int:
    """Return `offset` rounded up to a multiple of `size`."""
    return offset + (-offset % size)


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
