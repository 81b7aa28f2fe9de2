"""
A test set read from a recorded rosbag2 (MCAP or sqlite3): the real-robot case.

The bag's `joint_states` and `end_effector_pose` topics (any namespace) are paired by time
exactly as the learner pairs them live (pairing.pair_recorded: the joints interpolated at
each pose's capture time); the pairs are the test configurations and their ground-truth
poses.  Messages that fail the usual checks or the pairing's rules are skipped and counted,
and so are the poses the pairing drops.
"""

from pathlib import Path
from typing import Dict, Sequence, Tuple

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores

from .fields import stamp_ns
from .pairing import pair_recorded, PairingConfig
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
                  quaternion_tolerance: float = 1e-3,
                  pairing: PairingConfig = PairingConfig(),
                  ) -> Tuple[np.ndarray, np.ndarray, Dict[str, int]]:
    """Paired (q (N, n), T (N, 4, 4)) from the bag, and counts of the messages skipped."""
    path = Path(path)
    joints = JointMap(joint_names)
    skipped: Dict[str, int] = {}
    stamps, items = ([], []), ([], [])
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            connections = [_topic(reader.connections, t) for t in TOPICS]
            streams = {c.id: i for i, group in enumerate(connections) for c in group}
            chosen = [c for group in connections for c in group]
            for connection, _, raw in reader.messages(connections=chosen):
                msg = reader.deserialize(raw, connection.msgtype)
                stream = streams[connection.id]
                try:
                    if stream == 0:
                        item = joints.select(msg.name, msg.position)
                        if item is None:
                            continue          # another device's joints
                    else:
                        item = check_pose(msg, frame_id, quaternion_tolerance)
                except InvalidMessage as exc:
                    skipped[exc.reason] = skipped.get(exc.reason, 0) + 1
                    continue
                stamps[stream].append(stamp_ns(msg.header.stamp))
                items[stream].append(item)
    except BagError:
        raise
    except Exception as exc:      # rosbags raises many types for missing/torn bags
        raise BagError(f'{path}: cannot read the bag ({exc})') from None
    if not stamps[0] or not stamps[1]:
        raise BagError(f'{path}: no joint_states/end_effector_pose pairs (a stream is empty)')
    pairs, paired = pair_recorded(stamps[0], np.stack(items[0]), stamps[1],
                                  np.stack(items[1]), pairing)
    for counts in (paired.refused, paired.dropped):
        for reason, count in counts.items():
            skipped[reason] = skipped.get(reason, 0) + count
    if not pairs:
        raise BagError(f'{path}: no end_effector_pose bracketed by joint_states '
                       f'(skipped {skipped})')
    return np.stack([x.q for x in pairs]), np.stack([x.T for x in pairs]), skipped
