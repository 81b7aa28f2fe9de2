"""joint_states read from their CDR bytes: as rclpy's messages, and never from bad bytes."""

from kdecomp_ros.calibration.validation import InvalidMessage
from kdecomp_ros.ros.joint_state_cdr import JointStateCdr
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState


def _message(names, positions, frame='', sec=0, nanosec=0, velocity=()):
    msg = JointState(name=list(names), position=list(positions), velocity=list(velocity))
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    return msg


MESSAGES = [
    _message(['j1', 'j2', 'j3', 'j4', 'j5'], [0.1, -0.2, 0.3, 1.5, -3.0], sec=5, nanosec=7),
    # A driver's own order, gripper fingers and a frame_id of odd length (the alignment).
    _message(['shoulder', 'finger_joint_left', 'elbow_joint', 'wrist'], [1.0, 0.02, -1.0, 2.0],
             frame='base_link_x', sec=1_700_000_000, nanosec=999_999_999,
             velocity=[0.1, 0.0, -0.1, 0.2]),
    _message(['a'], [np.pi], frame='w'),
    _message([], []),
]


@pytest.mark.parametrize('msg', MESSAGES)
def test_bytes_read_as_the_message_they_were_serialised_from(msg):
    reader = JointStateCdr()
    assert reader.verified
    for _ in range(2):              # the second time from the names kept
        stamp, names, positions = reader.read(serialize_message(msg))
        assert stamp == msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert list(names) == list(msg.name)
        assert positions.tolist() == list(msg.position)


def test_names_are_read_again_when_they_change():
    reader = JointStateCdr()
    for msg in MESSAGES + MESSAGES[::-1]:
        assert list(reader.read(serialize_message(msg))[1]) == list(msg.name)
    # The same names, a different count of positions: read as sent (JointMap refuses it).
    short = _message(['j1', 'j2', 'j3', 'j4', 'j5'], [0.1, 0.2])
    assert reader.read(serialize_message(short))[2].tolist() == [0.1, 0.2]


def test_bytes_cut_short_are_malformed_and_leave_the_reader_intact():
    reader = JointStateCdr()
    data = serialize_message(MESSAGES[1])
    for keep in range(len(data) - 1, -1, -1):
        if keep >= 4 and _reads_whole(data[:keep]):
            continue                # rclpy pads its buffer: a few trailing bytes are spare
        with pytest.raises(InvalidMessage, match='malformed'):
            reader.read(data[:keep])
        # Whatever was cut, the next whole message reads right.
        assert list(reader.read(data)[1]) == list(MESSAGES[1].name)


def _reads_whole(data: bytes) -> bool:
    try:
        _, names, positions = JointStateCdr().read(data)
    except InvalidMessage:
        return False
    return list(names) == list(MESSAGES[1].name) and len(positions) == 4
