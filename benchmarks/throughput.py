"""
Driver rates: the learner on a driver + tracker load, beside raw rclpy on the same load.

The load is benchmarks/driver_load.py (joint_states and end_effector_pose on their own
schedules and stamps, the poses a few ms behind; paper5 on a smooth trajectory).  Each row
runs twice in turn: once with the raw rclpy echo of benchmarks/raw_probe.py, once with the
learner (a model trained offline by the core, mode concurrent) and the evaluator and the
recorder running (`--support off`: the learner alone, to tell its share of a saturated
machine from theirs).  A third process (this one) receives the answers on `predicted_pose`.

Reported per target: joint states answered (% of those sent in the window), latency from a
joint state's stamp to the reception of its answer (p50 / p99), and from its publication
(the stamp is the driver's schedule; it publishes `late` after it: the issue's latency, a
stamp set when published), poses learned (of the learnable pairs the learner formed: those
max_learn_rate_hz admits; and of the poses sent between the two statuses whose counters are
read: a status comes once a second), what it shed (predictions_skipped / poses_skipped of
its status, summed over the robots), CPU of the answering processes with their children (a
learning process) and of the evaluator + recorder (% of one core), that CPU per message
received (joint states + poses: the executor, DDS and the callbacks; lower than the cost of
one message answered alone when the node drains batches), the 1-minute load average at the
end of the row, and the ratio learner / raw. The driver's own lateness (p99) is printed
too: it is part of every latency from the stamp.
Not a test: numbers depend on the machine and its load.

    .venv/bin/python benchmarks/throughput.py [--loads 1k,4k,8robots] [--seconds 10]
        [--executor single|events] [--targets raw,learner] [--support on|off]
"""

import argparse
from dataclasses import dataclass
import os
from pathlib import Path
import struct
import sys
import tempfile
import threading
import time
from typing import Dict, List

from geometry_msgs.msg import PoseStamped
from kdecomp_ros import contract
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.model_io import save_model
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.graph.client import GraphClient
from kdecomp_ros.graph.processes import allocate_domain_id, ProcessGroup
from kdecomp_ros.ros import qos
from kdecomp_ros.ros.diagnostics import values_of as status_values
import numpy as np
import psutil
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
import yaml

BENCH = Path(__file__).resolve().parent
WARMUP = 3.0            # s of load before the measured window (discovery, first samples)
DRAIN = 2.0             # s after the load for answers still queued (they count, late)
ROBOT = 'paper5'        # driver_load's arm
# No sim_arm to publish the robot: the learner and evaluator get its description by parameter.
DESCRIPTION = {'robot_description': load_robot(ROBOT).description}


@dataclass
class Load:
    """A row of the table: per-robot rates and the number of robots (namespaces)."""

    name: str
    joint_rate: float
    pose_rate: float
    robots: int


LOADS = {'1k': Load('1 kHz joints + 250 Hz tracker', 1000.0, 250.0, 1),
         '4k': Load('4 kHz joints + 250 Hz tracker (overload)', 4000.0, 250.0, 1),
         '8robots': Load('8 robots x (125 Hz joints + 60 Hz tracker)', 125.0, 60.0, 8)}


def namespaces(load: Load) -> List[str]:
    """Return the namespace of each robot ('' for a single robot at the root)."""
    return [''] if load.robots == 1 else [f'robot{i}' for i in range(load.robots)]


def _topic(ns: str, name: str) -> str:
    return f'/{ns}/{name}' if ns else f'/{name}'


class AnswerProbe:
    """
    Receive the answers as cheaply as rclpy allows: raw CDR, EventsExecutor, own thread.

    Deserialising every answer in Python under the SingleThreadedExecutor made this
    receiving process, not the node measured, the bottleneck at 4 kHz.  The callback only
    keeps the bytes and the receive time; the stamps are read from the CDR afterwards.
    """

    def __init__(self, domain_id: int, topics: List[str]):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node('rates_answer_probe', context=self.context)
        self.received: Dict[str, list] = {t: [] for t in topics}
        for topic in topics:
            self.node.create_subscription(
                PoseStamped, topic, lambda raw, t=topic: self.received[t].append(
                    (raw, time.time_ns())), qos.SAMPLES, raw=True)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.1)

    def answers(self, topic: str) -> List[tuple]:
        """Return (stamp ns, receive ns) of every answer on `topic`."""
        out = []
        for raw, received in self.received[topic]:
            sec, nanosec = struct.unpack_from('<iI', raw, 4)   # after the CDR header
            out.append((sec * 1_000_000_000 + nanosec, received))
        return out

    def close(self) -> None:
        """
        Stop receiving.

        The spinning thread stops first: EventsExecutor.shutdown() or a context shutdown
        (which calls the executor's wake()) from another thread hangs while it spins.
        """
        self._stop.set()
        self._thread.join()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


# Learner status counters summed over the robots (contract keys).
COUNTERS = (contract.KEY_SAMPLES_LEARNED, contract.KEY_PAIRS, contract.KEY_PAIRS_THINNED,
            contract.KEY_PREDICTIONS_SKIPPED, contract.KEY_POSES_SKIPPED)


class _Sampler:
    """
    CPU seconds of some processes and the learners' counters, sampled every 0.25 s.

    A status is published once a `diagnostics_period`, so its counters are as of when it
    was published: that time (wall clock, ns) is kept per robot with them.
    """

    def __init__(self, pids: List[int], client: GraphClient, statuses: List[str]):
        self.procs = [psutil.Process(pid) for pid in pids]
        self.client, self.statuses = client, statuses
        self.samples = []                 # (time ns, cpu s, {counter: sum} or None)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _counters(self):
        """Return ({counter: sum over the robots}, [each robot's status time, ns]) or None."""
        latest = [self.client.latest_received(name) for name in self.statuses]
        if not latest or any(item is None for item in latest):
            return None
        values = [status_values(status) for _, status in latest]
        age = time.monotonic() - np.array([received for received, _ in latest])
        return ({key: sum(int(v.get(key, 0)) for v in values) for key in COUNTERS},
                (time.time_ns() - 1e9 * age).astype(np.int64))

    def _run(self) -> None:
        while not self._stop.wait(0.25):
            # With their children: a learner's learning process is part of its cost.
            cpu = sum(sum(c.cpu_times()[:2]) for p in self.procs
                      for c in [p] + p.children(recursive=True))
            self.samples.append((time.time_ns(), cpu, self._counters()))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def between(self, start: int, end: int):
        """
        Return CPU % of one core, {counter: increase} and each robot's (from, to) status times.

        Between two times (ns); the counters and spans are None without a status at both.
        """
        inside = [s for s in self.samples if start <= s[0] <= end]
        if len(inside) < 2:
            return float('nan'), None, None
        first, last = inside[0], inside[-1]
        cpu = 100 * (last[1] - first[1]) / ((last[0] - first[0]) / 1e9)
        if first[2] is None or last[2] is None:
            return cpu, None, None
        (before, since), (after, until) = first[2], last[2]
        return (cpu, {key: after[key] - before[key] for key in COUNTERS},
                list(zip(since, until)))


def _start_target(group: ProcessGroup, target: str, executor: str, ns: str, tmp: Path,
                  model: Path, learner_params: dict, with_support: bool) -> list:
    """Start one robot's processes; return (the answering one, evaluator and recorder)."""
    namespace = f'/{ns}' if ns else None
    if target == 'raw':
        return [group.start('raw_echo', namespace=namespace, executable=sys.executable,
                            args=[str(BENCH / 'raw_probe.py'), '--executor', executor])], []
    # The load's poses are stamped at capture: the offset is given (0), not estimated, so
    # every pair is learnable from the first (calibration/timing_gate.py).
    spun = {'executor': executor}
    params = {'model_path': str(model), 'mode': 'concurrent', 'estimate_time_offset': False,
              **DESCRIPTION, **spun, **learner_params}
    learner = group.start('learner', params, namespace=namespace)
    if not with_support:
        return [learner], []
    support = [group.start('evaluator', {**DESCRIPTION, **spun}, namespace=namespace),
               group.start('recorder', {'output': str(tmp / f'bag_{ns or "root"}'), **spun},
                           namespace=namespace)]
    return [learner], support


def _learner_status(ns: str) -> str:
    return contract.status_name(contract.LEARNER_NODE, contract.STATUS_LEARNER, ns)


def run_once(load: Load, target: str, executor: str, seconds: float, model: Path,
             learner_params: dict, with_support: bool = True) -> dict:
    """Run one load against one target; return its row."""
    tmp = Path(tempfile.mkdtemp(prefix=f'kdecomp_rates_{target}_'))
    group = ProcessGroup(allocate_domain_id(), tmp)
    spaces = namespaces(load)
    answer = 'raw_echo/predicted_pose' if target == 'raw' else 'learner/predicted_pose'
    client = GraphClient(group.domain_id, 'rates_client')
    probe = AnswerProbe(group.domain_id, [_topic(ns, answer) for ns in spaces])
    sampler = support_sampler = None
    try:
        started = [_start_target(group, target, executor, ns, tmp, model, learner_params,
                                 with_support) for ns in spaces]
        handles = [h for answering, _ in started for h in answering]
        support = [h for _, others in started for h in others]
        statuses = [_learner_status(ns) for ns in spaces] if target == 'learner' else []
        for status in statuses:
            client.wait_for_status(status, timeout=60)
        if not statuses:
            time.sleep(3.0)
        sampler = _Sampler([h.popen.pid for h in handles], client, statuses)
        support_sampler = _Sampler([h.popen.pid for h in support], client, [])
        stamps = tmp / 'stamps.npz'
        driver = group.start('driver_load', executable=sys.executable, args=[
            str(BENCH / 'driver_load.py'), '--joint-rate', str(load.joint_rate),
            '--pose-rate', str(load.pose_rate), '--seconds', str(WARMUP + seconds),
            '--namespaces', ','.join(spaces), '--stamps', str(stamps)])
        driver.popen.wait(timeout=WARMUP + seconds + 120)
        time.sleep(DRAIN)
        sampler.stop()
        support_sampler.stop()
        if driver.popen.returncode != 0 or not stamps.exists():
            raise RuntimeError(f'driver_load failed:\n{driver.log()}')
        sent = np.load(stamps)
    finally:
        for each in (sampler, support_sampler):
            if each is not None:
                each.stop()
        probe.close()
        client.close()
        group.stop_all()
    received = {ns: probe.answers(_topic(ns, answer)) for ns in spaces}
    row = _row(load, target, spaces, sent, received, sampler, seconds)
    if support:
        row['support_cpu_pct'] = support_sampler.between(row['start'], row['end'])[0]
    return row


def _row(load, target, spaces, sent, received, sampler, seconds) -> dict:
    """Summarise one run over the measured window (the last `seconds` of the load)."""
    published = answered = poses = 0
    latency, from_publication, late = [], [], []
    start = end = None
    for ns in spaces:
        joints = sent[f'joint_{ns}']
        start = int(joints[0] + WARMUP * 1e9) if start is None else start
        end = int(joints[-1])
        in_window = joints[joints >= start]
        late_ns = sent[f'late_{ns}'][joints >= start]
        published += len(in_window)
        late.extend(late_ns / 1e6)
        pose_stamps = sent[f'pose_{ns}']
        poses += int(np.sum(pose_stamps >= start))
        answers = {s: r for s, r in received[ns] if s >= start}
        hits = np.isin(in_window, np.fromiter(answers, dtype=np.int64, count=len(answers)))
        answered += int(hits.sum())
        delays = np.array([answers[s] - s for s in in_window[hits]], dtype=np.int64)
        latency.extend(delays / 1e6)
        # The stamp is the schedule's: the driver published it `late` ns after it.
        from_publication.extend((delays - late_ns[hits]) / 1e6)
    cpu, counters, spans = sampler.between(start, end)
    # The counters run between two statuses, not over the whole window: the poses sent then.
    counted_poses = sum(int(np.sum((sent[f'pose_{ns}'] >= a) & (sent[f'pose_{ns}'] <= b)))
                        for ns, (a, b) in zip(spaces, spans or []))
    lat, pub = np.array(latency), np.array(from_publication)
    messages_hz = (published + poses) / seconds
    return {'load': load.name, 'target': target, 'sent_hz': published / seconds,
            'cpu_us_per_message': 1e4 * cpu / messages_hz if messages_hz else float('nan'),
            'load_average': os.getloadavg()[0],
            'answered_pct': 100 * answered / max(published, 1),
            'p50_ms': _percentile(lat, 50), 'p99_ms': _percentile(lat, 99),
            'published_p50_ms': _percentile(pub, 50), 'published_p99_ms': _percentile(pub, 99),
            'poses': poses, 'counters': counters, 'counted_poses': counted_poses,
            'cpu_pct': cpu, 'driver_late_p99_ms': float(np.percentile(late, 99)),
            'start': start, 'end': end}


def _percentile(values: np.ndarray, q: float) -> float:
    """Return the q-th percentile of values, nan when there are none (nothing answered)."""
    return float(np.percentile(values, q)) if len(values) else float('nan')


def _fmt(value, spec: str) -> str:
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return '-'
    return format(value, spec)


def _learned(r: dict) -> str:
    """
    Return `learned of learnable pairs (%), of poses sent (%)`, '-' without counters (raw).

    Learnable: the pairs max_learn_rate_hz admits (pairs_thinned are not).
    """
    c = r['counters']
    if c is None:
        return '-'
    learned = c[contract.KEY_SAMPLES_LEARNED]
    learnable = c[contract.KEY_PAIRS] - c[contract.KEY_PAIRS_THINNED]
    return (f'{learned} of {learnable} learnable pairs ({100 * learned / max(learnable, 1):.1f}'
            f' %), {100 * learned / max(r["counted_poses"], 1):.0f} % of poses')


def _skipped(r: dict) -> str:
    c = r['counters']
    if c is None:
        return '-'
    return f'{c[contract.KEY_PREDICTIONS_SKIPPED]} / {c[contract.KEY_POSES_SKIPPED]}'


def table(rows: List[dict]) -> str:
    """Format the rows as Markdown, each learner row followed by its ratio to raw."""
    lines = ['| load | target | sent (joint states/s) | answered | latency p50 / p99 (ms) '
             '| from publication p50 / p99 (ms) | poses learned | skipped: predictions / poses '
             '| CPU (% of a core) | CPU us / message | evaluator + recorder CPU '
             '| driver late p99 (ms) | load average |',
             '|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|']
    raw = {}
    for r in rows:
        lines.append(f'| {r["load"]} | {r["target"]} | {r["sent_hz"]:.0f} | '
                     f'{r["answered_pct"]:.1f} % | {_fmt(r["p50_ms"], ".2f")} / '
                     f'{_fmt(r["p99_ms"], ".2f")} | {_fmt(r["published_p50_ms"], ".2f")} / '
                     f'{_fmt(r["published_p99_ms"], ".2f")} | {_learned(r)} | {_skipped(r)} | '
                     f'{_fmt(r["cpu_pct"], ".0f")} | {_fmt(r["cpu_us_per_message"], ".0f")} | '
                     f'{_fmt(r.get("support_cpu_pct"), ".0f")} | '
                     f'{r["driver_late_p99_ms"]:.2f} | {r["load_average"]:.1f} |')
        if r['target'].startswith('raw'):
            raw[r['load']] = r
        elif r['load'] in raw:
            b = raw[r['load']]
            answered = r['answered_pct'] / max(b['answered_pct'], 1e-9)
            lines.append(f'| | ratio to raw | | {answered:.3f} | '
                         f'{r["p50_ms"] / b["p50_ms"]:.1f}x / {r["p99_ms"] / b["p99_ms"]:.1f}x '
                         f'| {r["published_p50_ms"] / b["published_p50_ms"]:.1f}x / '
                         f'{r["published_p99_ms"] / b["published_p99_ms"]:.1f}x '
                         f'| | | {r["cpu_pct"] / b["cpu_pct"]:.1f}x | | | | |')
    return '\n'.join(lines)


def main() -> int:
    """Run the requested loads and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--loads', default='1k,4k,8robots',
                        help=f'comma list of {", ".join(LOADS)}')
    parser.add_argument('--targets', default='raw,learner')
    parser.add_argument('--executor', choices=('single', 'events'), default='events',
                        help="the nodes' executor parameter, and the raw echo's executor")
    parser.add_argument('--seconds', type=float, default=10.0, help='measured window')
    parser.add_argument('--param', action='append', default=[], metavar='NAME=VALUE',
                        help='a learner parameter (YAML value), e.g. answer_window=0.005 or '
                        'refits=in_place; repeatable')
    parser.add_argument('--support', choices=('on', 'off'), default='on',
                        help="the learner's evaluator and recorder (off: the learner alone)")
    args = parser.parse_args()
    learner_params = {}
    for item in args.param:
        name, sep, value = item.partition('=')
        if not sep or not name:
            parser.error(f'--param needs NAME=VALUE, got {item!r}')
        learner_params[name] = yaml.safe_load(value)
    tmp = Path(tempfile.mkdtemp(prefix='kdecomp_rates_model_'))
    robot = load_robot(ROBOT)
    decomp = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, 5)
    fit_offline(decomp, SimulatedArm(robot))
    save_model(tmp / 'model.npz', decomp)
    rows = []
    for key in args.loads.split(','):
        for target in args.targets.split(','):
            row = run_once(LOADS[key], target, args.executor, args.seconds, tmp / 'model.npz',
                           learner_params, args.support == 'on')
            row['target'] = f'{target} ({args.executor})'
            rows.append(row)
            print(table(rows[-1:]), flush=True)
    print()
    print(table(rows))
    return 0


if __name__ == '__main__':
    sys.exit(main())
