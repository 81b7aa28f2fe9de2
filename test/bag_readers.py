"""Read a bag back with two independent readers (rosbags and mcap_ros2) and compare."""

from pathlib import Path

from mcap_ros2.reader import read_ros2_messages
from rosbags.highlevel import AnyReader


def read_both(bag: Path) -> dict:
    """Decode every message with rosbags and with mcap_ros2; return per-topic counts."""
    counts = {}
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    mcap_counts = {}
    for mcap in bag.glob('*.mcap'):
        for message in read_ros2_messages(str(mcap)):
            assert message.ros_msg is not None
            topic = message.channel.topic
            mcap_counts[topic] = mcap_counts.get(topic, 0) + 1
    assert mcap_counts == counts
    return counts
