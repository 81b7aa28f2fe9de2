"""
What publishing one answer costs, by the readers it has (docs/RATES.md, phase 9).

A PoseStamped (the learner's `~/predicted_pose`) is published as CDR bytes at 1 kHz with
the learner's QoS (ros/qos.py SAMPLES: reliable, keep last 200) to subscriber processes of
this script: none, a best-effort one (a probe, RViz), a reliable one (the recorder matches
a reliable publisher as reliable), or both, as in benchmarks/throughput.py's 1 kHz row.
Printed per reader set: the publishing thread's CPU per publish (mean, p50) and the wall
time (mean, p99).  `--publication-mode` sets rmw_fastrtps's RMW_FASTRTPS_PUBLICATION_MODE
(SYNCHRONOUS, the default, sends in the caller; ASYNCHRONOUS hands it to a thread of
FastDDS).  Not a test: numbers depend on the machine and its load.

    .venv/bin/python benchmarks/publish_cost.py [--count 5000]
        [--publication-mode SYNCHRONOUS|ASYNCHRONOUS]
"""

import argparse
import os
import subprocess
import sys
import time

from geometry_msgs.msg import PoseStamped
from kdecomp_ros.graph.processes import allocate_domain_id
from kdecomp_ros.ros import qos
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

TOPIC = 'predicted_pose'
READERS = {'none': (), 'best effort': ('best_effort',), 'reliable': ('reliable',),
           'both': ('best_effort', 'reliable')}
DISCOVERY = 5.0         # s for the readers to match before the first publish
WARMUP = 500            # publishes left out of the figures


def _reader(reliability: str, seconds: float) -> int:
    """Subscribe raw to TOPIC for `seconds` (a child process of this script)."""
    rclpy.init()
    node = rclpy.create_node('publish_cost_reader')
    profile = QoSProfile(depth=1000, reliability=ReliabilityPolicy[reliability.upper()])
    node.create_subscription(PoseStamped, TOPIC, lambda data: None, profile, raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass                    # terminated by the writer once its row is measured
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _measure(count: int) -> dict:
    """Publish `count` answers at 1 kHz; return the per-publish CPU and wall times (us)."""
    node = rclpy.create_node('publish_cost_writer')
    publisher = node.create_publisher(PoseStamped, TOPIC, qos.SAMPLES)
    data = serialize_message(PoseStamped())
    time.sleep(DISCOVERY)
    matched = publisher.get_subscription_count()
    cpu, wall = np.empty(count), np.empty(count)
    for k in range(count):
        started_cpu, started = time.thread_time_ns(), time.perf_counter_ns()
        publisher.publish(data)
        cpu[k] = time.thread_time_ns() - started_cpu
        wall[k] = time.perf_counter_ns() - started
        time.sleep(0.001)
    node.destroy_node()
    cpu, wall = cpu[WARMUP:] / 1e3, wall[WARMUP:] / 1e3
    return {'matched': matched, 'cpu_mean': cpu.mean(), 'cpu_p50': np.median(cpu),
            'wall_mean': wall.mean(), 'wall_p99': np.percentile(wall, 99)}


def main() -> int:
    """Print one Markdown row per reader set."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--count', type=int, default=5000)
    parser.add_argument('--publication-mode', choices=('SYNCHRONOUS', 'ASYNCHRONOUS'),
                        default='SYNCHRONOUS')
    parser.add_argument('--reader', choices=('best_effort', 'reliable'), help=argparse.SUPPRESS)
    parser.add_argument('--seconds', type=float, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.reader:
        return _reader(args.reader, args.seconds)
    os.environ['RMW_FASTRTPS_PUBLICATION_MODE'] = args.publication_mode
    os.environ['ROS_DOMAIN_ID'] = str(allocate_domain_id())
    seconds = DISCOVERY + args.count / 1000.0 * 1.5 + 5.0
    print(f'publication mode {args.publication_mode}, {args.count} publishes at 1 kHz')
    print('| readers | matched | CPU us / publish: mean / p50 | wall us: mean / p99 |')
    print('|---|---:|---:|---:|')
    rclpy.init()
    try:
        for name, readers in READERS.items():
            children = [subprocess.Popen([sys.executable, __file__, '--reader', r,
                                          '--seconds', str(seconds)]) for r in readers]
            try:
                row = _measure(args.count)
            finally:
                for child in children:
                    child.terminate()
                    child.wait(timeout=10)
            print(f'| {name} | {row["matched"]} | {row["cpu_mean"]:.1f} / '
                  f'{row["cpu_p50"]:.1f} | {row["wall_mean"]:.1f} / {row["wall_p99"]:.1f} |',
                  flush=True)
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
