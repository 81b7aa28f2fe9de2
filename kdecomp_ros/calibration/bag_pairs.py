"""
Calibration pairs from a recorded bag of normal operation: the learner's pairing, offline.

The bag's `joint_states` and `end_effector_pose` topics (any namespace) are read with the
learner's message checks (joints by name in the description's order, a driver's other
joints ignored; one pose frame, unit quaternions) and paired by time as the learner pairs
them live (`pair_recorded`: joints interpolated at the pose stamp minus the time offset).
The held-out split is by time blocks, not random rows: neighbouring pairs of a trajectory
are nearly equal, so a random split would measure interpolation between twins.
"""

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Dict, Optional, Sequence, Tuple

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores

from .bag_test_set import BagError, TOPICS
from .fields import stamp_ns
from .pairing import pair_recorded, PairingConfig
from .validation import check_pose, InvalidMessage, JointMap

__all__ = ['RecordedStreams', 'holdout_split', 'pair_streams', 'read_streams']

# Unit quaternions as the learner checks them.
_QUATERNION_TOLERANCE = 1e-3
# Time blocks of the held-out split: enough that the held-out ones spread over the run.
_BLOCKS = 10


@dataclass
class RecordedStreams:
    """
    Both streams of a bag, stamps in ns, and the count of messages skipped per reason.

    `bag_start_ns` is the bag's first message (its recording time), the origin of the
    times `kdecomp analyze` reports.
    """

    joint_stamps: np.ndarray
    q: np.ndarray
    pose_stamps: np.ndarray
    T: np.ndarray
    skipped: Dict[str, int] = field(default_factory=dict)
    bag_start_ns: int = 0

    def between(self, start: Optional[float], end: Optional[float]) -> 'RecordedStreams':
        """
        Return the messages stamped from `start` to `end` s after the bag's start (None: open).

        BagError when a stream has nothing left there.
        """
        lo = -np.inf if start is None else self.bag_start_ns + start * 1e9
        hi = np.inf if end is None else self.bag_start_ns + end * 1e9
        joints = (self.joint_stamps >= lo) & (self.joint_stamps <= hi)
        poses = (self.pose_stamps >= lo) & (self.pose_stamps <= hi)
        if not joints.any() or not poses.any():
            raise BagError(f'no joint_states or no end_effector_pose between {start} s and '
                           f'{end} s of the bag ({joints.sum()} and {poses.sum()} messages)')
        return RecordedStreams(self.joint_stamps[joints], self.q[joints],
                               self.pose_stamps[poses], self.T[poses], dict(self.skipped),
                               self.bag_start_ns)


def _connections(reader, suffix: str) -> list:
    found = [c for c in reader.connections if c.topic.rstrip('/').split('/')[-1] == suffix]
    if len({c.topic for c in found}) != 1:
        present = sorted({c.topic for c in reader.connections}) or ['none']
        raise BagError(f'needs exactly one {suffix} topic, found '
                       f'{sorted({c.topic for c in found}) or "none"} '
                       f'(topics present: {", ".join(present)})')
    return found


def read_streams(path, joint_names: Sequence[str]) -> RecordedStreams:
    """Read and check both streams; BagError when the bag cannot give pairs (says why)."""
    path = Path(path)
    joints = JointMap(joint_names)
    skipped: Dict[str, int] = {}
    rows = ([], [], [], [])
    frame = None
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            bag_start = int(reader.start_time)
            groups = [_connections(reader, topic) for topic in TOPICS]
            poses = {c.id for c in groups[1]}
            chosen = [c for group in groups for c in group]
            for connection, _, raw in reader.messages(connections=chosen):
                msg = reader.deserialize(raw, connection.msgtype)
                stamp = stamp_ns(msg.header.stamp)
                try:
                    if connection.id in poses:
                        frame = msg.header.frame_id if frame is None else frame
                        rows[2].append(stamp)
                        rows[3].append(check_pose(msg, frame, _QUATERNION_TOLERANCE))
                        continue
                    q = joints.select(msg.name, msg.position)
                except InvalidMessage as exc:
                    if connection.id in poses:
                        rows[2].pop()
                    skipped[exc.reason] = skipped.get(exc.reason, 0) + 1
                    continue
                if q is None:
                    skipped['no_known_names'] = skipped.get('no_known_names', 0) + 1
                    continue
                rows[0].append(stamp)
                rows[1].append(q)
    except BagError as exc:
        raise BagError(f'{path}: {exc}') from None
    except Exception as exc:      # rosbags raises many types for missing/torn bags
        raise BagError(f'{path}: cannot read the bag ({exc})') from None
    if not rows[1]:
        raise BagError(f'{path}: no joint_states message names the joints '
                       f'{list(joint_names)} (another robot?; skipped: {skipped or "none"})')
    if not rows[3]:
        raise BagError(f'{path}: no usable end_effector_pose message (skipped: '
                       f'{skipped or "none"})')
    return RecordedStreams(np.array(rows[0], dtype=np.int64), np.stack(rows[1]),
                           np.array(rows[2], dtype=np.int64), np.stack(rows[3]), skipped,
                           bag_start)


def pair_streams(streams: RecordedStreams, time_offset: float,
                 max_joint_speed: Optional[float] = None
                 ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Return pose stamps (M,) ns, q (M, n), T (M, 4, 4) paired at `time_offset` (s).

    `max_joint_speed` (rad/s) is the learner's parameter of that name: faster joint states
    are refused as glitches (default: the learner's default).
    """
    config = PairingConfig(time_offset=time_offset)
    if max_joint_speed is not None:
        config = replace(config, max_joint_speed=max_joint_speed)
    pairs, _ = pair_recorded(streams.joint_stamps, streams.q, streams.pose_stamps, streams.T,
                             config)
    if not pairs:
        raise BagError('no joint_states/end_effector_pose pairs: no pose lies between two '
                       'joint states close enough in time')
    return (np.array([p.stamp for p in pairs], dtype=np.int64), np.stack([p.q for p in pairs]),
            np.stack([p.T for p in pairs]))


def holdout_split(stamps: np.ndarray, fraction: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return boolean masks (train, held out) over time-ordered pairs.

    The run is cut into _BLOCKS blocks of equal duration and round(fraction * _BLOCKS)
    of them, spread evenly over the run, are held out (at least one if fraction > 0).
    """
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f'holdout must be in [0, 1), got {fraction}')
    span = max(int(stamps[-1] - stamps[0]), 1)
    block = np.minimum((stamps - stamps[0]) * _BLOCKS // span, _BLOCKS - 1)
    count = int(round(fraction * _BLOCKS)) if fraction > 0 else 0
    count = max(count, 1) if fraction > 0 else 0
    chosen = np.floor((np.arange(count) + 0.5) * _BLOCKS / max(count, 1)).astype(int)
    held = np.isin(block, chosen)
    return ~held, held
