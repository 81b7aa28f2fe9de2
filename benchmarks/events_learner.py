"""
The learner node spun by rclpy's EventsExecutor instead of the SingleThreadedExecutor.

For the executor comparison of benchmarks/throughput.py (`--executor events`): the same
node class and parameters, only the executor differs.  Benchmark use only: the node's
`~/start_offline_phase` coroutine is not exercised here (see benchmarks/executor_probe.py).

    .venv/bin/python benchmarks/events_learner.py --ros-args -p model_path:=...
"""

import sys

from kdecomp_ros.nodes.learner import Learner
from probe_spin import spin_until_signal
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions


def main() -> int:
    """Spin a Learner under the EventsExecutor until SIGINT."""
    rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    node = Learner()
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        spin_until_signal(executor)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
