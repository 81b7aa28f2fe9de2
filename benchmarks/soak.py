"""
Soak and load of the live graph: whether the learner keeps up, stays fast, stays small.

Part 1, soak (`--minutes`, default 10): sim_arm at `--rate` Hz (default 1000, paper5, arm
moving at 1 rad/s to a new random target every 1.5 s, as a program drives it), a learner
from a trained paper5 model learning online in mode concurrent, an evaluator every second.
Printed per minute (a minute runs from one learner status to the next, and the joint
states in it are counted by stamp): samples learned as a share of the learnable joint
states published (one pose per joint state; learnable: those max_learn_rate_hz admits),
pairs thinned to that rate, pairs shed because the learner was behind and pairs refused by
its online guards, latency of `learner/predicted_pose` (receive time minus the joint state's stamp:
transport + prediction + transport) p50/p99, the learner's RSS, error-level diagnostics;
then RSS at start and end and the growth.
Part 2, load: 8 sim_arm + 8 learners in 8 namespaces on this machine, every arm at each of
`--load-rates` Hz for `--load-seconds` s: the joint states published and the share the
learners took in (answered on predicted_pose, which every learner does for each joint state
it processes, before learning from it; status names do not carry the namespace, so
samples_learned cannot be told apart per learner), with latency and total CPU.

    .venv/bin/python benchmarks/soak.py                 # make soak: both parts, full length
    .venv/bin/python benchmarks/soak.py --minutes 1 --no-load --json
"""

import argparse
import json
import os
from pathlib import Path
import sys
import tempfile
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from kdecomp_ros import contract
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.model_io import load_model, save_model
from kdecomp_ros.core.recipes import recipe_rng, train_offline
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.graph.client import GraphClient
from kdecomp_ros.graph.processes import allocate_domain_id, ProcessGroup
from kdecomp_ros.ros import qos
from kdecomp_ros.ros.conversions import stamp_ns
import numpy as np
import psutil
from sensor_msgs.msg import JointState

ROBOT = load_robot('paper5')
ERROR = DiagnosticStatus.ERROR[0]
# A program's pace: a new random target every 1.5 s, the arms at 1 rad/s per joint.
TARGET_PERIOD = 1.5

# Throughput per joint state is measured: sim_arm's idealised tracker, a pose with every
# joint state at its stamp (its realistic 120 Hz tracker would cap samples learned at the
# pose rate).  benchmarks/real_streams.py runs the real set-up's streams.
ONE_POSE_PER_STATE = {'tracker_rate_hz': 0.0}
# Those stamps are exact: the learners take the offset as given (0), so no pair waits for an
# estimate (calibration/timing_gate.py).
EXACT_STAMPS = {'estimate_time_offset': False}
# Counted per window from the learner status: learned, thinned (beyond max_learn_rate_hz),
# shed (the learner was behind) and refused by the online guards; the four explain where
# the published samples went.
WINDOW_COUNTS = (contract.KEY_SAMPLES_LEARNED, contract.KEY_PAIRS_THINNED,
                 contract.KEY_POSES_SKIPPED, contract.KEY_UPDATES_REFUSED)


def trained_model(path: Path) -> Path:
    """Write a paper5 model (2 chains, grid 5) trained offline with the core."""
    decomp = make_decomposition('psom', ROBOT.joint_names, ROBOT.lower, ROBOT.upper, 5)
    train_offline(decomp, SimulatedArm(ROBOT), recipe_rng(0))
    save_model(path, decomp)
    return path


class Probe:
    """Counts joint states, learner predictions (with latency) and diagnostics in one namespace."""

    def __init__(self, client: GraphClient, namespace: str = ''):
        node = client.node
        self.namespace = namespace
        prefix = f'{namespace}/' if namespace else ''
        self.lock = threading.Lock()
        self.joint_states = 0
        self.stamps = []              # joint-state stamps (ns), to count them per status window
        self.first_stamp = None       # of the first joint state received
        self.predicted = 0
        self.latencies = []
        self.learned = None          # newest samples_learned of the learner status
        self.counted_at = None       # (status stamp ns, {key: count}) of the newest status
        self.rejected = None
        self.errors = []              # (status name, message) at level ERROR
        node.create_subscription(JointState, f'{prefix}joint_states', self._on_joints,
                                 qos.SAMPLES)
        node.create_subscription(PoseStamped, f'{prefix}learner/predicted_pose',
                                 self._on_predicted, qos.SAMPLES)
        if not namespace:
            # Status names carry the node name, not its namespace: one learner only.
            node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, self._on_diagnostics,
                                     qos.DIAGNOSTICS)

    def _on_joints(self, msg) -> None:
        with self.lock:
            self.joint_states += 1
            if not self.namespace:
                self.stamps.append(stamp_ns(msg.header.stamp))
                if self.first_stamp is None:
                    self.first_stamp = self.stamps[-1]

    def _on_predicted(self, msg) -> None:
        latency = (time.time_ns() - stamp_ns(msg.header.stamp)) / 1e6
        with self.lock:
            self.predicted += 1
            self.latencies.append(latency)

    def _on_diagnostics(self, msg) -> None:
        with self.lock:
            for status in msg.status:
                level = status.level[0] if isinstance(status.level, bytes) else status.level
                values = {kv.key: kv.value for kv in status.values}
                if (status.name == contract.LEARNER_STATUS
                        and contract.KEY_SAMPLES_LEARNED in values):
                    self.learned = int(values[contract.KEY_SAMPLES_LEARNED])
                    self.counted_at = (stamp_ns(msg.header.stamp),
                                       {k: int(values.get(k, 0)) for k in WINDOW_COUNTS})
                    self.rejected = int(values[contract.KEY_SAMPLES_REJECTED])
                if int(level) == ERROR:
                    self.errors.append((status.name, status.message))

    def published_between(self, start_ns: int, end_ns: int) -> int:
        """Count the joint states stamped in (start_ns, end_ns]; forget those before end_ns."""
        with self.lock:
            stamps = np.sort(np.asarray(self.stamps, dtype=np.int64))
            self.stamps = stamps[stamps > end_ns].tolist()
        return int(np.count_nonzero((stamps > start_ns) & (stamps <= end_ns)))

    def take(self):
        """Return (joint states, predicted, latencies, learned, rejected, errors); reset."""
        with self.lock:
            out = (self.joint_states, self.predicted, self.latencies, self.learned,
                   self.rejected, self.errors)
            self.joint_states, self.predicted, self.latencies, self.errors = 0, 0, [], []
        return out


def wait_learning(probe: Probe, timeout: float = 60.0, status: bool = True) -> None:
    """Wait until the learner reports learned samples (without `status`: predicts)."""
    deadline = time.monotonic() + timeout
    while not (probe.learned if status else probe.predicted):
        if time.monotonic() > deadline:
            raise TimeoutError('the learner never reported learned samples')
        time.sleep(0.2)


def wander(client: GraphClient, namespaces, period: float, seed: int = 0):
    """Start a thread that sends random joint targets to every namespace; returns a stopper."""
    rng = np.random.default_rng(seed)
    stop = threading.Event()
    pubs = [client.node.create_publisher(JointState, f'{ns}/joint_command' if ns else
                                         'joint_command', qos.COMMAND) for ns in namespaces]

    def run():
        while not stop.wait(period):
            for pub in pubs:
                q = ROBOT.random_configurations(1, rng)[0]
                pub.publish(JointState(name=ROBOT.joint_names, position=q.tolist()))
    thread = threading.Thread(target=run, daemon=True)
    thread.start()

    def stopper():
        stop.set()
        thread.join(5.0)            # before the client (and its publishers) go away
    return stopper


def percentile(values, q):
    """Return a percentile, or nan for no values."""
    return float(np.percentile(values, q)) if len(values) else float('nan')


def soak(args, tmp: Path) -> dict:
    """Run part 1 and return its figures."""
    domain = allocate_domain_id()
    model = trained_model(tmp / 'model.npz')
    rows = []
    with ProcessGroup(domain, tmp / 'soak_logs') as group:
        group.start('sim_arm', {'joint_state_rate_hz': float(args.rate),
                                'max_joint_velocity': 1.0, **ONE_POSE_PER_STATE})
        learner = group.start('learner', {'model_path': str(model), **EXACT_STAMPS})
        group.start('evaluator', {'period': 1.0, 'test_size': 1000})
        client = GraphClient(domain, 'soak_probe')
        probe = Probe(client)
        stop_wander = wander(client, [''], TARGET_PERIOD)
        try:
            wait_learning(probe)
            # The first window starts at a learner status stamped after the probe's first
            # joint state: the probe's joint_states subscription is matched by then
            # (discovery is per topic), so no window counts from before it could see them.
            deadline = time.monotonic() + 30.0
            while probe.first_stamp is None or probe.counted_at[0] <= probe.first_stamp:
                if time.monotonic() > deadline:
                    raise TimeoutError('the probe never received a joint state')
                time.sleep(0.1)
            proc = psutil.Process(learner.popen.pid)
            rss_start = proc.memory_info().rss
            probe.take()
            # A window runs from one learner status to another, and the joint states counted
            # in it are those stamped between the two: the 1 Hz status and the window's edges
            # then cannot disagree by up to a second of samples.
            last_stamp, last_counts = probe.counted_at
            window = 60.0 if args.minutes >= 2 else args.minutes * 20   # s: a row per window
            start = time.monotonic()
            for k in range(1, round(args.minutes * 60 / window) + 1):
                time.sleep(max(0.0, start + k * window - time.monotonic()))
                group.check()
                _, _, lat, _, rejected, errors = probe.take()
                stamp, counts = probe.counted_at
                seen = probe.published_between(last_stamp, stamp)
                delta = {k: counts[k] - last_counts[k] for k in WINDOW_COUNTS}
                rss = proc.memory_info().rss
                thinned = delta[contract.KEY_PAIRS_THINNED]
                rows.append({'t_min': round((time.monotonic() - start) / 60, 2),
                             'published': seen, 'learned': delta[contract.KEY_SAMPLES_LEARNED],
                             'learned_pct': 100.0 * delta[contract.KEY_SAMPLES_LEARNED]
                             / max(seen - thinned, 1),
                             'thinned': thinned, 'shed': delta[contract.KEY_POSES_SKIPPED],
                             'refused': delta[contract.KEY_UPDATES_REFUSED],
                             'rejected_total': rejected,
                             'p50_ms': percentile(lat, 50), 'p99_ms': percentile(lat, 99),
                             'rss_mb': rss / 2 ** 20, 'errors': len(errors),
                             'error_examples': sorted({f'{n}: {m}' for n, m in errors})[:3]})
                last_stamp, last_counts = stamp, counts
                print(format_row(rows[-1]), flush=True)
            rss_end = proc.memory_info().rss
            saved = client.trigger('/learner/save_model', 10.0)
        finally:
            stop_wander()
            client.close()
        codes = group.stop_all()
        for node in group.nodes:
            if codes[node.name] != 0:      # the logs go with the temporary directory
                print(f'--- {node.name} exited {codes[node.name]}:\n{node.log_tail(40)}',
                      file=sys.stderr)
    final = load_model(model)
    finite = all(np.all(np.isfinite(c.to_arrays()['weights'])) for c in final.chains)
    return {'rate_hz': args.rate, 'minutes': args.minutes, 'rows': rows,
            'rss_start_mb': rss_start / 2 ** 20, 'rss_end_mb': rss_end / 2 ** 20,
            'rss_growth_pct': 100.0 * (rss_end - rss_start) / rss_start,
            'saved': saved[0], 'model_finite': bool(finite), 'exit_codes': codes}


def format_row(row: dict) -> str:
    """Render one soak window as a table row."""
    return (f'| {row["t_min"]:6.2f} | {row["published"]:8d} | {row["learned"]:8d} | '
            f'{row["learned_pct"]:6.2f} | {row["thinned"]:7d} | {row["shed"]:6d} | '
            f'{row["refused"]:7d} | '
            f'{row["p50_ms"]:7.2f} | {row["p99_ms"]:7.2f} | '
            f'{row["rss_mb"]:7.1f} | {row["errors"]:3d} |')


def load(args, tmp: Path) -> list:
    """Run part 2: 8 arms + 8 learners; return one row per per-arm rate."""
    domain = allocate_domain_id()
    model = trained_model(tmp / 'load_model.npz')
    namespaces = [f'/arm{k}' for k in range(args.load_arms)]
    rows = []
    for rate in args.load_rates:
        with ProcessGroup(domain, tmp / f'load_logs_{rate}') as group:
            learners = []
            for ns in namespaces:
                group.start('sim_arm', {'joint_state_rate_hz': float(rate),
                                        'max_joint_velocity': 1.0, **ONE_POSE_PER_STATE},
                            namespace=ns)
                learners.append(group.start('learner', {'model_path': str(model),
                                                        **EXACT_STAMPS},
                                            namespace=ns))
            client = GraphClient(domain, 'load_probe')
            probes = [Probe(client, ns) for ns in namespaces]
            stop_wander = wander(client, namespaces, TARGET_PERIOD)
            try:
                for probe in probes:
                    wait_learning(probe, timeout=120, status=False)
                for probe in probes:
                    probe.take()
                cpu = [psutil.Process(h.popen.pid) for h in group.nodes]
                for c in cpu:
                    c.cpu_percent()
                time.sleep(args.load_seconds)
                group.check()
                taken = [p.take() for p in probes]
                cpu_total = sum(c.cpu_percent() for c in cpu)
            finally:
                stop_wander()
                client.close()
            group.stop_all()
        published = sum(t[0] for t in taken)
        learned = sum(t[1] for t in taken)        # predicted = taken in by the learner
        latencies = [x for t in taken for x in t[2]]
        rows.append({'per_arm_hz': rate, 'arms': len(namespaces),
                     'offered_hz': published / args.load_seconds,
                     'learned_hz': learned / args.load_seconds,
                     'learned_pct': 100.0 * learned / max(published, 1),
                     'p50_ms': percentile(latencies, 50), 'p99_ms': percentile(latencies, 99),
                     'cpu_pct': cpu_total})
        r = rows[-1]
        print(f'| {rate:6g} | {r["arms"]} | {r["offered_hz"]:8.0f} | {r["learned_hz"]:8.0f} | '
              f'{r["learned_pct"]:6.2f} | {r["p50_ms"]:8.2f} | {r["p99_ms"]:8.2f} | '
              f'{r["cpu_pct"]:5.0f} |', flush=True)
    return rows


def main(argv=None) -> int:
    """Run the soak and the load test; print tables (and JSON with --json)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=10.0, help='soak length')
    parser.add_argument('--rate', type=float, default=1000.0, help='sim_arm rate of the soak')
    parser.add_argument('--no-soak', action='store_true', help='skip part 1')
    parser.add_argument('--no-load', action='store_true', help='skip part 2')
    parser.add_argument('--load-arms', type=int, default=8)
    parser.add_argument('--load-rates', type=lambda s: [float(v) for v in s.split(',')],
                        default=[50.0, 100.0, 200.0, 400.0], help='per-arm rates, Hz')
    parser.add_argument('--load-seconds', type=float, default=30.0)
    parser.add_argument('--json', type=Path, help='also write the figures to this file')
    args = parser.parse_args(argv)
    if args.minutes <= 0 or args.rate <= 0 or args.load_seconds <= 0 or args.load_arms < 1:
        parser.error('--minutes, --rate, --load-seconds and --load-arms must be positive')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    result = {}
    with tempfile.TemporaryDirectory(prefix='kdecomp_soak_') as tmp:
        tmp = Path(tmp)
        if not args.no_soak:
            print(f'## Soak: paper5, concurrent, sim_arm {args.rate:g} Hz, '
                  f'{args.minutes:g} min')
            print('| t (min) | published | learned | learned % of learnable | thinned | shed | '
                  'refused | p50 ms | p99 ms | RSS MB | errors |')
            print('|---|---|---|---|---|---|---|---|---|---|---|')
            result['soak'] = soak(args, tmp)
            s = result['soak']
            print(f'RSS start {s["rss_start_mb"]:.1f} MB, end {s["rss_end_mb"]:.1f} MB, '
                  f'growth {s["rss_growth_pct"]:+.2f} %; model finite {s["model_finite"]}; '
                  f'exit codes {s["exit_codes"]}')
        if not args.no_load:
            print(f'\n## Load: {args.load_arms} sim_arm + {args.load_arms} learners in '
                  f'namespaces, {args.load_seconds:g} s per rate')
            print('| per-arm Hz | arms | published Hz | taken in Hz | taken in % | p50 ms | '
                  'p99 ms | CPU % |')
            print('|---|---|---|---|---|---|---|---|')
            result['load'] = load(args, tmp)
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
