"""
recorder: write topics to a rosbag2 directory with MCAP storage, from raw subscriptions.

Messages are stored as the CDR bytes received, stamped with their receive time.  Topics
that appear later are picked up by a periodic graph scan; the bag is flushed every
`flush_period` seconds (what a hard kill can lose) and finalised on SIGINT or SIGTERM.
"""

from datetime import datetime
import importlib
import sys

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .. import contract
from ..recording.bag_writer import BagWriter, BagWriterError
from ..ros.params import as_float, as_str, as_str_list, declare_parameters, ParamSpec
from ..ros.spin import EXECUTOR_SPEC, run_node

DEFAULT_TOPICS = [contract.JOINT_STATES, contract.END_EFFECTOR_POSE, contract.JOINT_COMMAND,
                  contract.LEARNER_PREDICTED_POSE, contract.DIAGNOSTICS]

SPECS = [
    ParamSpec('topics', DEFAULT_TOPICS, 'Topics to record; relative names resolve in the node '
              'namespace.', as_str_list()),
    ParamSpec('output', '', 'Bag directory to create (must not exist); empty: '
              'rosbag2_<date>-<time> in the working directory.', as_str()),
    ParamSpec('discovery_period', 0.5, 'Seconds between scans for requested topics that '
              'appeared.', as_float(0.0, low_open=True)),
    ParamSpec('flush_period', 1.0, 'Seconds between chunk flushes: the most a hard kill can '
              'lose.', as_float(0.0, low_open=True)),
    EXECUTOR_SPEC,
]

# Match whatever the publishers offer (reliable or best effort), like `ros2 bag record`.
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.BEST_AVAILABLE,
                        durability=DurabilityPolicy.VOLATILE)


def message_class(msgtype: str):
    """Import the Python class of a message type such as 'sensor_msgs/msg/JointState'."""
    package, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


class Recorder(Node):
    """Subscribe raw to the requested topics and append every message to the bag."""

    def __init__(self):
        super().__init__('recorder')
        params = declare_parameters(self, SPECS)
        self.topics = {self.resolve_topic_name(t): t for t in params['topics']}
        output = params['output'] or datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
        self.bag = BagWriter(output)
        self._recorded = {}
        self.create_timer(params['discovery_period'], self._discover)
        self.create_timer(params['flush_period'], self.bag.flush)
        self.get_logger().info(f'recording {sorted(self.topics)} to {output}')
        self._discover()

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic not in self.topics or topic in self._recorded:
                continue
            msgtype = types[0]
            try:
                self.bag.add_topic(topic, msgtype)
                cls = message_class(msgtype)
            except (BagWriterError, ImportError, AttributeError, ValueError) as exc:
                self.get_logger().error(f'cannot record {topic}: {exc}', once=True)
                continue
            self._recorded[topic] = self.create_subscription(
                cls, topic, lambda data, t=topic: self._store(t, data), RECORD_QOS, raw=True)
            self.get_logger().info(f'subscribed to {topic} [{msgtype}]')

    def _store(self, topic: str, data: bytes) -> None:
        self.bag.write(topic, self.get_clock().now().nanoseconds, data)

    def close(self) -> None:
        """Finalise the bag and report what was written."""
        self.bag.close()
        counts = ', '.join(f'{t}: {n}' for t, n in sorted(self.bag.counts.items()))
        missing = sorted(set(self.topics) - set(self.bag.counts))
        report = (f'bag {self.bag.path} closed; messages {counts or "none"}'
                  + (f'; never seen: {", ".join(missing)}' if missing else ''))
        if rclpy.ok():
            self.get_logger().info(report)
        else:
            # After SIGINT/SIGTERM the context is shut down and /rosout is gone.
            print(f'[recorder] {report}', file=sys.stderr)


def main(args=None) -> int:
    """Run the recorder until SIGINT or SIGTERM, then finalise the bag."""
    return run_node(Recorder, 'recorder', args, finalise=Recorder.close)


if __name__ == '__main__':
    sys.exit(main())
