"""
The live recalibration scenario behind `kdecomp demo`.

sim_arm (paper5) on its realistic defaults -- joint states at 500 Hz, a tracker at 120 Hz whose
frames arrive 8 ms late, stamped on arrival, 3 % lost, small pose noise -- and the learner
(trig), evaluator and recorder run as separate processes on a private ROS_DOMAIN_ID.  The
learner pairs the two streams by time and estimates the tracker's offset itself.  The
scenario calls `learner/start_offline_phase` (Algorithms 1-2), lets the robot work as a
program drives it (a new random target every 1-2 s, reached at sim_arm's 1 rad/s), puts a
0.4 m tool on the arm and switches the learner to N2-only adaptation, then removes the tool,
shifts every encoder by +10 deg and switches to concurrent learning (Algorithm 3).  It prints
one progress line per second, stops every process, and turns the bag into plots and a report
whose summary gives the offset the learner estimated.
"""

from dataclasses import dataclass
from datetime import datetime
import math
from pathlib import Path
import signal
import sys
import threading
import time
from typing import Optional, TextIO

import numpy as np

from ..analysis.bag_data import read_bag
from ..analysis.plots import plot_all
from ..analysis.report import format_table, offset_line, segment_rows, write_report
from ..core.robot import load_robot
from ..graph.client import GraphClient
from ..graph.processes import allocate_domain_id, ProcessGroup
from ..ros.diagnostics import level_name, values_of

__all__ = ['FULL', 'QUICK', 'Schedule', 'run_demo']

ROBOT = 'paper5'
TOOL = [0.4, 0.0, 0.0]
ENCODER_SHIFT_DEG = 10.0
TRACKER_DELAY = 0.008       # s: sim_arm's tracker frames arrive this late, stamped on arrival
# The robot's work: a new random target every 1-2 s (as a program drives an arm).
SEGMENT_S = (1.0, 2.0)


@dataclass(frozen=True)
class Schedule:
    """
    How long each stage of the scenario lasts.

    The intact robot works for `baseline` seconds; each deformation stage lasts until the
    learner has learned `tool` / `encoder` more samples (so a slow, shared machine gets the
    same adaptation, only later), or `stage_timeout` seconds at most.
    """

    baseline: float
    tool: int
    encoder: int
    stage_timeout: float = 240.0
    evaluator_period: float = 1.0
    startup_timeout: float = 60.0
    offline_timeout: float = 300.0


FULL = Schedule(baseline=10.0, tool=4000, encoder=6000)
QUICK = Schedule(baseline=3.0, tool=2500, encoder=3500)


class _Progress(threading.Thread):
    """Print the stage, the learner's counters and the newest test-set error every second."""

    def __init__(self, client: GraphClient, stream: TextIO, start: float):
        super().__init__(daemon=True)
        self.client, self.stream, self.start_time = client, stream, start
        self.stage = 'starting'
        self.stopped = threading.Event()
        self.live = stream.isatty()

    def line(self) -> str:
        learner = self.client.latest_with_key('samples_learned')
        test = self.client.latest('evaluator: test set')
        text = f'[{time.monotonic() - self.start_time:6.1f} s] {self.stage:<26}'
        if learner:
            v = values_of(learner)
            text += (f' | {v.get("phase", "?")}/{v.get("mode", "?")} '
                     f'learned {v.get("samples_learned", "?"):>6}')
        if test:
            v = values_of(test)
            text += (f' | test set mean {_mm(v.get("mean_mm"))} q95 {_mm(v.get("q95_mm"))}'
                     f' ({level_name(test.level)})')
        return text

    def run(self) -> None:
        while not self.stopped.wait(1.0):
            if self.live:
                self.stream.write('\r' + self.line()[:150].ljust(150))
            else:
                self.stream.write(self.line() + '\n')
            self.stream.flush()

    def stop(self) -> None:
        self.stopped.set()
        self.join(timeout=2.0)
        if self.live:
            self.stream.write('\n')


def _mm(text: Optional[str]) -> str:
    try:
        return f'{float(text):8.3f} mm'
    except (TypeError, ValueError):
        return '       ? mm'


def _learned(client: GraphClient) -> int:
    status = client.latest_with_key('samples_learned')
    return int(values_of(status)['samples_learned']) if status else 0


def _work(client: GraphClient, group: ProcessGroup, robot, rng: np.random.Generator,
          seconds: float, samples: int = 0) -> None:
    """
    Drive the arm as a program does: a new random target every 1-2 s (SEGMENT_S).

    For `seconds`, or, with `samples`, until the learner reports that many more samples
    learned (its 1 Hz status) or `seconds` have passed.
    """
    now = time.monotonic()
    end, next_target = now + seconds, now
    target = _learned(client) + samples
    while time.monotonic() < end and not (samples and _learned(client) >= target):
        group.check()
        if time.monotonic() >= next_target:
            client.command(robot.joint_names, robot.random_configurations(1, rng)[0])
            next_target = time.monotonic() + rng.uniform(*SEGMENT_S)
        time.sleep(0.05)


def _set(client: GraphClient, node: str, values: dict) -> None:
    """Set parameters on a node of the graph; raise if it refuses any."""
    refused = [f'{name}: {r.reason}' for name, r in
               zip(values, client.set_parameters(node, values)) if not r.successful]
    if refused:
        raise RuntimeError(f'{node} refused ' + '; '.join(refused))


def _terminate(signum, frame):
    raise KeyboardInterrupt


def run_demo(out: Path, schedule: Schedule = FULL, domain_id: Optional[int] = None,
             stream: TextIO = sys.stdout) -> Path:
    """Run the scenario; return the bag directory (plots and report.md are beside it)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bag = out / datetime.now().strftime('bag_%Y%m%d_%H%M%S')
    domain_id = domain_id if domain_id is not None else allocate_domain_id()
    robot = load_robot(ROBOT)
    rng = np.random.default_rng(0)
    previous = signal.signal(signal.SIGTERM, _terminate)
    start = time.monotonic()
    group = ProcessGroup(domain_id, out / 'logs')
    client = progress = None
    try:
        group.start('sim_arm', {'robot': ROBOT, 'position_noise_std': 1e-4,
                                'orientation_noise_std': 2e-4, 'seed': 1,
                                'tracker_delay': TRACKER_DELAY, 'tracker_stamp': 'receive'})
        # trig: the learner that follows a deformation within seconds on trajectories
        # (docs/LEARNERS.md); pose_time_offset 0 and estimated online; the rotation noise
        # is sim_arm's 0.2 mrad scaled by the learner's 1 mm over sim_arm's 0.1 mm.
        group.start('learner', {'mode': 'concurrent', 'learner_type': 'trig', 'grid': [3],
                                'pose_time_offset': 0.0, 'estimate_time_offset': True,
                                'tracker_orientation_noise': 2e-3})
        group.start('evaluator', {'period': schedule.evaluator_period})
        group.start('recorder', {'output': str(bag.resolve()),
                                 'topics': ['joint_states', 'end_effector_pose', 'joint_command',
                                            'learner/predicted_pose', '/diagnostics',
                                            '/parameter_events']})
        client = GraphClient(domain_id)
        progress = _Progress(client, stream, start)
        progress.start()
        progress.stage = 'offline phase (Alg. 1-2)'
        ok, message = client.trigger('learner/start_offline_phase', schedule.offline_timeout,
                                     service_timeout=schedule.startup_timeout)
        if not ok:
            raise RuntimeError(f'offline phase failed: {message}')
        stream.write(('\n' if progress.live else '') + f'offline phase: {message}\n')
        progress.stage = 'working, intact robot'
        _work(client, group, robot, rng, schedule.baseline)
        progress.stage = 'tool 0.4 m, N2-only'
        # The learner switches first: samples of the deformed arm learned concurrently, even a
        # few, bend N1, which N2 alone can then never undo (Appendix B).
        _set(client, 'learner', {'mode': 'n2_only'})
        _set(client, 'sim_arm', {'tool_offset': TOOL})
        _work(client, group, robot, rng, schedule.stage_timeout, schedule.tool)
        progress.stage = 'encoders +10 deg, concurrent'
        _set(client, 'learner', {'mode': 'concurrent'})
        _set(client, 'sim_arm', {'tool_offset': [0.0, 0.0, 0.0],
                                 'encoder_offset': [math.radians(ENCODER_SHIFT_DEG)] * robot.n})
        _work(client, group, robot, rng, schedule.stage_timeout, schedule.encoder)
        # Let the evaluator report the final state before the graph stops.
        time.sleep(2.0 * schedule.evaluator_period)
    finally:
        if progress:
            progress.stop()
        if client:
            client.close()
        codes = group.stop_all()
        signal.signal(signal.SIGTERM, previous)
    stream.write('stopped: ' + ', '.join(f'{n} ({c})' for n, c in codes.items()) + '\n')
    data = read_bag(bag)
    plots = plot_all(data, out)
    report = write_report(data, plots, out)
    stream.write(f'\nSummary (from {bag.name}, {time.monotonic() - start:.0f} s):\n')
    stream.write(format_table(segment_rows(data), markdown=False) + '\n')
    stream.write(f'\n{offset_line(data)} (sim_arm: tracker frames {TRACKER_DELAY * 1e3:g} ms '
                 f'late, stamped on arrival)\n')
    stream.write(f'\nwrote {report}, {", ".join(p.name for p in plots)} and the bag {bag}\n')
    return bag
