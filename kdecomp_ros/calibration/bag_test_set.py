"""
A test set read from a recorded rosbag2 (MCAP or sqlite3): the real-robot case.

The bag's `joint_states` and `end_effector_pose` topics (any namespace) are paired by
header stamp exactly as the learner pairs them live; the pairs are the test configurations
and their ground-truth poses.  Messages that fail the usual checks are skipped and counted.
"""

from pathlib import Path
from typing import Dict, Sequence, Tuple

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores

from .fields import stamp_ns
from .stamp_sync import StampSync
from .validation import check_pose, InvalidMessage, JointMap
from ..errors import BagFileError

__all__ = ['BagError', 'read_test_set']

TOPICS = ('joint_states', 'end_effector_pose')


class BagError(BagFileError):
    """A bag that gives no usable test set; the message says why."""


def _topic(connections, suffix: str) -> list:
    found = [c for c in connections if c.topic.rstrip('/').split('/')[-1] == suffix]
    if len({c.topic for c in found}) != 1:
        raise BagError(f'needs exactly one {suffix} topic, found '
                       f'{sorted({c.topic for c in found}) or "none"}')
    return found


def read_test_set(path, joint_names: Sequence[str], frame_id: str,
                  quaternion_tolerance: float = 1e-3, tolerance_ns: int = 100_000,
                  ) -> Tuple[np.ndarray, np.ndarray, Dict[str, int]]:
    """Paired (q (N, n), T (N, 4, 4)) from the bag, and counts of the messages skipped."""
    path = Path(path)
    joints = JointMap(joint_names)
    sync = StampSync(tolerance_ns, max_future_ns=2 ** 62)
    skipped: Dict[str, int] = {}
    qs, Ts = [], []
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            connections = [_topic(reader.connections, t) for t in TOPICS]
            streams = {c.id: i for i, group in enumerate(connections) for c in group}
            chosen = [c for group in connections for c in group]
            for connection, _, raw in reader.messages(connections=chosen):
                msg = reader.deserialize(raw, connection.msgtype)
                stream = streams[connection.id]
                try:
                    item = (joints.positions(msg.name, msg.position) if stream == 0
                            else check_pose(msg, frame_id, quaternion_tolerance))
                    result = sync.add(stream, stamp_ns(msg.header.stamp), item, 0)
                except InvalidMessage as exc:
                    skipped[exc.reason] = skipped.get(exc.reason, 0) + 1
                    continue
                if result.pair is not None:
                    qs.append(result.pair.first)
                    Ts.append(result.pair.second)
    except BagError:
        raise
    except Exception as exc:      # rosbags raises many types for missing/torn bags
        raise BagError(f'{path}: cannot read the bag ({exc})') from None
    if not qs:
        raise BagError(f'{path}: no joint_states/end_effector_pose pairs with matching stamps')
    return np.stack(qs), np.stack(Ts), skipped
