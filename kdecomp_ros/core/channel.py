"""
Messages between a learner and its worker process, and a learner that never waits for it.

multiprocessing's Pipe writes a message above 16 kB as two writes, its length first.  A
reader that polls, sees the length and calls recv() then waits for the rest, for as long
as the scheduler keeps the writer off the CPU.  A worker at low priority on a busy
machine is kept off for tens of ms, and the learner's answers waited behind it (a weights
report of paper5 PSOM is ~15 kB).  Its writes wait too once the socket's buffer is full,
which small messages fill long before their bytes do (each takes a kernel buffer of its
own).  Here every message is one length-prefixed pickle on a local socket pair:
`receive` takes the bytes that have arrived and returns the messages that are complete;
`post` writes what the socket takes now and keeps the rest for later calls.  Neither
waits.  `send` (the worker's) waits until the whole message is written.
"""

import multiprocessing
import pickle
import select
import socket
import struct
import time
from typing import Any, Callable, List, Optional, Tuple

__all__ = ['Channel', 'channel_pair', 'Worker']

_LENGTH = struct.Struct('!Q')
_CHUNK = 1 << 16


class Channel:
    """One end: `send` a picklable object, `receive` the complete ones that arrived."""

    def __init__(self, sock: socket.socket):
        self.socket = sock
        self._buffer = bytearray()
        self._outgoing = bytearray()
        self._closed = False

    def send(self, message: Any) -> None:
        """Send `message` (after what `post` kept); waits while the socket's buffer is full."""
        self._outgoing += _framed(message)
        self.socket.sendall(self._outgoing)
        self._outgoing.clear()

    def post(self, message: Any) -> None:
        """Send `message` without waiting: the bytes the socket cannot take yet are kept."""
        self._outgoing += _framed(message)
        self.flush()

    def flush(self) -> None:
        """Write as much of what `post` kept as the socket takes now."""
        while self._outgoing:
            try:
                sent = self.socket.send(self._outgoing, socket.MSG_DONTWAIT)
            except BlockingIOError:
                return
            del self._outgoing[:sent]

    def wait(self, timeout: Optional[float] = None) -> bool:
        """
        Wait until bytes arrive or `timeout` s pass (None: forever); True if they did.

        Meanwhile what `post` kept is written: the other end may be waiting for it.
        """
        end = None if timeout is None else time.monotonic() + timeout
        while True:
            self.flush()
            writing = [self.socket] if self._outgoing else []
            left = None if end is None else max(0.0, end - time.monotonic())
            readable, writable, _ = select.select([self.socket], writing, [], left)
            if readable:
                return True
            if not writable:
                return False

    def receive(self) -> List[Any]:
        """
        Return the messages complete now, oldest first, without waiting.

        EOFError once the other end is closed and every message it sent was returned.
        """
        self.flush()
        while True:
            try:
                chunk = self.socket.recv(_CHUNK, socket.MSG_DONTWAIT)
            except BlockingIOError:
                break
            if not chunk:
                self._closed = True
                break
            self._buffer += chunk
        messages = []
        while len(self._buffer) >= _LENGTH.size:
            (size,) = _LENGTH.unpack_from(self._buffer)
            end = _LENGTH.size + size
            if len(self._buffer) < end:
                break
            messages.append(pickle.loads(self._buffer[_LENGTH.size:end]))
            del self._buffer[:end]
        if self._closed and not messages:
            raise EOFError('the other end of the channel is closed')
        return messages

    def close(self) -> None:
        self.socket.close()


def _framed(message: Any) -> bytes:
    blob = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    return _LENGTH.pack(len(blob)) + blob


def channel_pair() -> Tuple[Channel, socket.socket]:
    """Return this process's end and the socket for the worker's (pass it to the Process)."""
    ours, theirs = socket.socketpair()
    return Channel(ours), theirs


class Worker:
    """A spawned worker process, `target(its socket, *args)`, and our end of its channel."""

    def __init__(self, target: Callable[..., None], args: tuple, name: str):
        # spawn: a fork of a process with DDS threads running may deadlock the child.
        context = multiprocessing.get_context('spawn')
        self.channel, theirs = channel_pair()
        self.process = context.Process(target=target, args=(theirs, *args), daemon=True,
                                       name=name)
        self.process.start()
        theirs.close()

    def stop(self) -> None:
        """Stop the worker (it also stops by itself once our end is closed)."""
        self.process.terminate()
        self.process.join(timeout=5.0)
        self.channel.close()
