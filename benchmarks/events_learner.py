"""
The learner node spun by rclpy's EventsExecutor instead of the SingleThreadedExecutor.

For the executor comparison of benchmarks/throughput.py (`--executor events`): the same
node class and parameters, only the executor differs.  Benchmark use only: the node's
`~/start_offline_phase` coroutine is not exercised here (see benchmarks/executor_probe.py).

    .venv/bin/python benchmarks/events_learner.py --ros-args -p model_path:=...
"""

import sys

from kdecomp_ros.nodes.learner import Learner
from probe_spin import run_until_signal
from rclpy.experimental import EventsExecutor


def main() -> int:
    """Spin a Learner under the EventsExecutor until SIGINT."""
    return run_until_signal(Learner, EventsExecutor, sys.argv)


if __name__ == '__main__':
    sys.exit(main())
