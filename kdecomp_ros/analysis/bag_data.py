"""
Read a recorded run (rosbag2 MCAP) into plain arrays.

What is read: the evaluator's `<name>: test set` and `<name>: online` statuses and the
learner's status (the one carrying `samples_learned`: its phase and mode changes become
events) from /diagnostics, the joint states, and, when recorded, /parameter_events for the
deformations applied to sim_arm (`tool_offset`, `encoder_offset`).  Times are the bag's
receive times in seconds from the first message.
"""

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Dict, List, Tuple

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import ReaderError

from .. import contract
from ..errors import BagFileError

__all__ = ['BagData', 'BagDataError', 'event_groups', 'read_bag', 'Series']

_EVENT_PARAMETERS = {'tool_offset', 'encoder_offset'}


class BagDataError(BagFileError):
    """The bag cannot be analysed; the message names what is missing."""


@dataclass
class Series:
    """A time series of diagnostic values: t (s) and one array per key."""

    t: np.ndarray
    values: Dict[str, np.ndarray]
    levels: List[str] = field(default_factory=list)

    def __len__(self) -> int:
        """Return the number of points."""
        return len(self.t)


@dataclass
class BagData:
    """Everything the plots and the report need from one recorded run."""

    path: Path
    duration: float
    topic_counts: Dict[str, int]
    test_set: Series
    online: Series
    learner: Series
    events: List[Tuple[float, str]]
    joint_names: List[str]
    joint_positions: np.ndarray


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return float('nan')


def _level_name(level: int) -> str:
    """Return OK, WARN, ERROR or STALE for a DiagnosticStatus level."""
    names = contract.LEVEL_NAMES
    return names[level] if 0 <= level < len(names) else str(level)


def _series(rows: List[Tuple[float, Dict[str, str], int]], keys) -> Series:
    t = np.array([r[0] for r in rows], dtype=float)
    values = {k: np.array([_number(r[1].get(k, 'nan')) for r in rows]) for k in keys}
    return Series(t, values, [_level_name(r[2]) for r in rows])


def _event_text(name: str, value) -> str:
    """Short label of a sim_arm deformation: 'tool [0.4, 0, 0] m', 'encoders +10 deg'."""
    values = list(value.double_array_value)
    if name == 'tool_offset':
        return 'tool [' + ', '.join(f'{v:g}' for v in values) + '] m'
    degrees = [math.degrees(v) for v in values]
    if degrees and max(degrees) - min(degrees) < 1e-9:
        return f'encoders {degrees[0]:+g} deg'
    return 'encoders [' + ', '.join(f'{v:+g}' for v in degrees) + '] deg'


def event_groups(data: 'BagData', merge_seconds: float = 1.0) -> List[Tuple[float, str]]:
    """
    Join events closer than `merge_seconds` into one label.

    A deformation and the learner mode switch that answers it are one step of a scenario.
    """
    groups: List[List] = []
    for t, text in data.events:
        if groups and t - groups[-1][0] < merge_seconds:
            groups[-1][1] += ', ' + text
        else:
            groups.append([t, text])
    return [(t, text) for t, text in groups]


def read_bag(path) -> BagData:
    """Read a bag directory made by the recorder (or any rosbag2 with these topics)."""
    path = Path(path)
    if not path.exists():
        raise BagDataError(f'{path}: no such bag directory')
    try:
        reader = AnyReader([path])
        reader.open()
    except (ReaderError, OSError, ValueError) as exc:
        raise BagDataError(f'{path}: not a readable rosbag2 bag ({exc})') from None
    test_rows, online_rows, learner_rows = [], [], []
    events, joints = [], []
    learner_state = {}
    names: List[str] = []
    counts: Dict[str, int] = {}
    start, end = reader.start_time, reader.end_time
    try:
        for connection, stamp, raw in reader.messages():
            topic = connection.topic
            counts[topic] = counts.get(topic, 0) + 1
            t = (stamp - start) * 1e-9
            if topic == contract.DIAGNOSTICS:
                msg = reader.deserialize(raw, connection.msgtype)
                for status in msg.status:
                    values = {kv.key: kv.value for kv in status.values}
                    level = int(status.level[0] if isinstance(status.level, bytes)
                                else status.level)
                    what = contract.status_what(status.name)
                    if what == contract.STATUS_TEST_SET:
                        test_rows.append((t, values, level))
                    elif what == contract.STATUS_ONLINE:
                        online_rows.append((t, values, level))
                    elif contract.KEY_SAMPLES_LEARNED in values:
                        learner_rows.append((t, values, level))
                        for key in (contract.KEY_PHASE, contract.KEY_MODE):
                            if key in values and learner_state.get(key) != values[key]:
                                learner_state[key] = values[key]
                                events.append((t, f'{key} {values[key]}'))
            elif topic.endswith(contract.JOINT_STATES):
                msg = reader.deserialize(raw, connection.msgtype)
                if not names:
                    names = list(msg.name)
                if list(msg.name) == names:
                    joints.append(np.asarray(msg.position, dtype=float))
            elif topic == '/parameter_events':
                msg = reader.deserialize(raw, connection.msgtype)
                for parameter in msg.changed_parameters:
                    if parameter.name in _EVENT_PARAMETERS:
                        events.append((t, _event_text(parameter.name, parameter.value)))
    finally:
        reader.close()
    missing = []
    if not test_rows:
        missing.append("/diagnostics with an evaluator '<name>: test set' status")
    if not joints:
        missing.append('joint_states')
    if missing:
        raise BagDataError(f'{path}: bag lacks {" and ".join(missing)} '
                           f'(topics present: {", ".join(sorted(counts)) or "none"})')
    return BagData(
        path=path, duration=(end - start) * 1e-9, topic_counts=counts,
        test_set=_series(test_rows, contract.METRIC_KEYS),
        online=_series(online_rows, contract.METRIC_KEYS),
        learner=_series(learner_rows, (contract.KEY_SAMPLES_LEARNED,
                                       contract.KEY_SAMPLES_REJECTED,
                                       contract.KEY_TIME_OFFSET_MS)),
        events=sorted(events), joint_names=names,
        joint_positions=np.array(joints))
