"""
Recover a rosbag2 MCAP directory whose recorder was killed before it could finalise.

After a SIGKILL the MCAP file has its header and the chunks flushed so far, possibly a torn
last record, and no summary, footer or metadata.yaml, so rosbags cannot open it.  `recover`
streams the records with the `mcap` library, keeps every message of every complete chunk
(a torn chunk is dropped whole: its CRC or its length cannot be trusted) and writes a new,
finalised rosbag2 directory with the same topics, types and raw CDR payloads.  What is lost
is what the recorder had not flushed yet: at most `flush_period` seconds (see
docs/RELIABILITY.md).
"""

from dataclasses import dataclass, field
import itertools
from pathlib import Path
import shutil
import struct
from typing import Dict, List

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import CRCValidationError, StreamReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

from ..errors import BagFileError

__all__ = ['RecoveryError', 'RecoveryReport', 'needs_recovery', 'recover']


class RecoveryError(BagFileError):
    """The directory holds no MCAP file with a readable header."""


@dataclass
class RecoveryReport:
    """What `recover` found: messages kept per topic, and how the file ended."""

    source: Path
    output: Path
    counts: Dict[str, int] = field(default_factory=dict)
    files: List[str] = field(default_factory=list)
    torn_tail: bool = False        # the last record was incomplete (the kill hit a write)
    end: str = ''                  # why reading stopped

    @property
    def messages(self) -> int:
        """Return the number of messages recovered."""
        return sum(self.counts.values())


def needs_recovery(bag: Path) -> bool:
    """Tell whether `bag` is a rosbag2 directory without metadata.yaml but with MCAP data."""
    bag = Path(bag)
    return bag.is_dir() and not (bag / 'metadata.yaml').exists() and any(bag.glob('*.mcap'))


def _read_messages(path: Path, report: RecoveryReport):
    """Yield (channel, schema, message) of the complete records of one MCAP file."""
    schemas: Dict[int, Schema] = {}
    channels: Dict[int, Channel] = {}
    with open(path, 'rb') as f:
        records = StreamReader(f, validate_crcs=True).records
        for index in itertools.count():
            try:
                record = next(records)
            except StopIteration:
                report.end = 'end of file (complete MCAP)'
                return
            except (McapError, CRCValidationError, EOFError, struct.error, ValueError) as exc:
                if index == 0:
                    raise RecoveryError(f'{path}: no readable MCAP header ({exc})') from None
                report.torn_tail = True
                report.end = f'torn tail: {type(exc).__name__} {exc}'.strip()
                return
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message) and record.channel_id in channels:
                channel = channels[record.channel_id]
                yield channel, schemas.get(channel.schema_id), record


def recover(bag, output) -> RecoveryReport:
    """
    Write a finalised copy of `bag` (a possibly unfinished rosbag2 MCAP directory) to `output`.

    `output` must not exist.  Raises RecoveryError when no MCAP file is there or none has a
    readable header.
    """
    bag, output = Path(bag), Path(output)
    files = sorted(bag.glob('*.mcap')) if bag.is_dir() else []
    if not files:
        raise RecoveryError(f'{bag}: no .mcap file to recover')
    if output.exists():
        raise RecoveryError(f'{output} exists already; refusing to overwrite it')
    report = RecoveryReport(bag, output, files=[f.name for f in files])
    typestore = get_typestore(Stores.ROS2_JAZZY)
    writer = Writer(output, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connections = {}
    try:
        for path in files:
            for channel, schema, message in _read_messages(path, report):
                connection = connections.get(channel.topic)
                if connection is None:
                    msgtype = schema.name if schema is not None else ''
                    if msgtype not in typestore.types:
                        continue            # the recorder only writes known types
                    connection = writer.add_connection(channel.topic, msgtype,
                                                       typestore=typestore)
                    connections[channel.topic] = connection
                    report.counts[channel.topic] = 0
                writer.write(connection, message.log_time, message.data)
                report.counts[channel.topic] += 1
    except BaseException:
        writer.close()
        shutil.rmtree(output, ignore_errors=True)
        raise
    writer.close()
    return report
