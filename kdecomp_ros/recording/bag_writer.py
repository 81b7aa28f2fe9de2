"""
A rosbag2 MCAP writer for raw CDR messages, with bounded loss on a hard kill.

rosbags keeps the MCAP chunk being filled in memory (up to 1 MiB) and writes the summary
and metadata.yaml only on close.  `flush()` closes the pending chunk and pushes it to the
operating system, so a SIGKILL loses at most what arrived since the last flush; the chunks
already written stay readable by a streaming MCAP reader (see docs/RELIABILITY.md).

Why `flush()` reaches past rosbags' public API.  The public Writer of rosbags 0.11.9 offers
open, add_connection, write, close, abort, set_compression and set_custom_data: nothing that
writes the pending chunk before close, and its StorageWriter protocol has no such method
either.  Without it a hard kill would lose up to a whole 1 MiB chunk (minutes of a 30 Hz
stream); writing the MCAP ourselves through the `mcap` package would bound the loss by
bytes only, not by time, and would mean writing rosbag2's metadata.yaml by hand.  So
`flush()` calls the MCAP storage's `close_chunk()` and flushes its file (`chunk.msgs`,
`close_chunk`, `bio` of rosbags.rosbag2.storage_mcap.McapWriter).  rosbags is pinned
(requirements.txt) and `_check_storage` refuses to start, with a traceback naming these
attributes, on a rosbags whose MCAP storage no longer has them.
"""

from pathlib import Path
from typing import Dict

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

from ..errors import BagFileError

__all__ = ['BagWriter', 'BagWriterError']


class BagWriterError(BagFileError):
    """The bag cannot be written (output exists, unknown message type, ...)."""


class BagWriter:
    """Write raw CDR messages of several topics into one new rosbag2 MCAP directory."""

    def __init__(self, path):
        self.path = Path(path)
        if self.path.exists():
            raise BagWriterError(f'{self.path} exists already; refusing to overwrite it')
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        try:
            self._writer.open()
        except OSError as exc:
            raise BagWriterError(f'{self.path}: cannot create the bag: {exc.strerror}') from None
        _check_storage(self._writer.storage)
        self._connections = {}
        self.counts: Dict[str, int] = {}

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Register a topic of a ROS 2 message type such as 'sensor_msgs/msg/JointState'."""
        if topic in self._connections:
            return
        if msgtype not in self._typestore.types:
            raise BagWriterError(f'{topic}: message type {msgtype} is not known to rosbags')
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self._typestore)
        self.counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Append one serialised message, stamped with its receive time."""
        self._writer.write(self._connections[topic], timestamp_ns, data)
        self.counts[topic] += 1

    def flush(self) -> None:
        """Write the pending chunk to disk now (bounds what a hard kill can lose)."""
        storage = self._writer.storage
        # rosbags exposes no flush (module docstring), but its MCAP storage can close a chunk
        # early.  A chunk without messages (only schema/channel records) waits, as its time
        # range is unset.
        if storage is not None and storage.chunk.msgs:
            storage.close_chunk()
            storage.bio.flush()

    def close(self) -> None:
        """Finish the MCAP summary and write metadata.yaml."""
        if self._writer.storage is not None:
            self._writer.close()


def _check_storage(storage) -> None:
    """Refuse a rosbags MCAP storage without the members `flush` relies on (see above)."""
    missing = [name for name in ('chunk', 'close_chunk', 'bio') if not hasattr(storage, name)]
    if missing:
        raise RuntimeError(f'rosbags {type(storage).__name__} lacks {", ".join(missing)}: '
                           'BagWriter.flush needs the rosbags version of requirements.txt')
