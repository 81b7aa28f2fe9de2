"""
Throughput of the learner node: sim_arm at a high rate, learner learning in `concurrent`.

Starts sim_arm (paper5, default 1 kHz, the arm wandering between random targets) and a
learner that loads a model trained offline with the core, lets it learn online for
`--seconds`, and prints: the fraction of published samples answered (each is predicted, then
learned), the samples learned, the p50/p99 latency
from a pose's stamp to the reception of its `~/predicted_pose` by a third process, and the
learner's CPU use.  Not a test: numbers depend on the machine and its load.

    .venv/bin/python benchmarks/throughput.py [--rate 1000] [--seconds 10]
"""

import argparse
from pathlib import Path
import sys
import tempfile
import threading
import time

from geometry_msgs.msg import PoseStamped
from kdecomp_ros import contract
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.model_io import save_model
from kdecomp_ros.core.recipes import recipe_rng, train_offline
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.graph.client import GraphClient
from kdecomp_ros.graph.processes import allocate_domain_id, ProcessGroup
from kdecomp_ros.ros import qos
from kdecomp_ros.ros.conversions import stamp_ns
from kdecomp_ros.ros.diagnostics import values_of as status_values
import numpy as np
import psutil
from sensor_msgs.msg import JointState


def learned(client) -> int:
    """Return samples_learned from a fresh learner status."""
    return int(status_values(client.wait_for_status(contract.LEARNER_STATUS, timeout=10))
               [contract.KEY_SAMPLES_LEARNED])


def main() -> int:
    """Run the benchmark and print its table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rate', type=float, default=1000.0, help='sim_arm joint_state_rate_hz')
    parser.add_argument('--seconds', type=float, default=10.0, help='measured window')
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix='kdecomp_bench_'))
    robot = load_robot('paper5')
    decomp = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, 5)
    train_offline(decomp, SimulatedArm(robot), recipe_rng(0))
    save_model(tmp / 'model.npz', decomp)
    group = ProcessGroup(allocate_domain_id(), tmp)
    group.start('sim_arm', {'joint_state_rate_hz': args.rate, 'max_joint_velocity': 1.0})
    learner = group.start('learner', {'model_path': str(tmp / 'model.npz'),
                                      'mode': 'concurrent'})
    client = GraphClient(group.domain_id, 'benchmark_client')
    lock = threading.Lock()
    window = {'on': False, 'published': 0, 'latency': []}

    def on_joints(msg):
        with lock:
            if window['on']:
                window['published'] += 1

    def on_predicted(msg):
        now = client.node.get_clock().now().nanoseconds
        with lock:
            if window['on']:
                window['latency'].append((now - stamp_ns(msg.header.stamp)) / 1e6)

    node = client.node
    node.create_subscription(JointState, 'joint_states', on_joints, qos.SAMPLES)
    node.create_subscription(PoseStamped, 'learner/predicted_pose', on_predicted, qos.SAMPLES)
    command = node.create_publisher(JointState, 'joint_command', qos.COMMAND)
    rng = np.random.default_rng(0)
    node.create_timer(0.5, lambda: command.publish(JointState(
        name=robot.joint_names, position=robot.random_configurations(1, rng)[0].tolist())))
    try:
        client.wait_for_status(contract.LEARNER_STATUS, timeout=30)
        time.sleep(3.0)                              # warm-up: discovery, first samples
        process = psutil.Process(learner.popen.pid)
        start_learned = learned(client)
        process.cpu_percent(None)
        with lock:
            window['on'] = True
        time.sleep(args.seconds)
        with lock:
            window['on'] = False
        cpu = process.cpu_percent(None)
        time.sleep(1.5)                              # let the learner drain its queue
        end_learned = learned(client)
    finally:
        client.close()
        group.stop_all()
    latency = np.array(window['latency'])
    # Every joint state the learner processes is answered on ~/predicted_pose before it is
    # learned from, so answers / published (same window, same probe) is the fraction kept up
    # with.  samples_learned comes from the 1 Hz status, so its window edges are +-1 s.
    fraction = len(latency) / max(window['published'], 1)
    rows = [('sim_arm rate (Hz)', f'{args.rate:g}'), ('window (s)', f'{args.seconds:g}'),
            ('samples published', window['published']),
            ('samples learned (status, +-1 s)', end_learned - start_learned),
            ('fraction answered', f'{100 * fraction:.1f} %'),
            ('predicted_pose received', len(latency)),
            ('latency p50 (ms)', f'{np.percentile(latency, 50):.2f}' if len(latency) else '-'),
            ('latency p99 (ms)', f'{np.percentile(latency, 99):.2f}' if len(latency) else '-'),
            ('learner CPU (% of one core)', f'{cpu:.0f}')]
    width = max(len(r[0]) for r in rows)
    for key, value in rows:
        print(f'{key:<{width}}  {value}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
