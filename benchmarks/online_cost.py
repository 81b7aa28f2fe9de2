"""
CPU per learned sample of the online learner on a trajectory: what a live learner pays.

paper5, trained offline (PSOM grid 5, trig grid 3), then `--samples` trajectory samples
(a new random target every 1.5 s, 1 rad/s per joint, 117 Hz) of the robot after a 5 deg
encoder shift through `OnlineLearner.learn`, as the learner node calls it, in each mode.
Printed per learner and mode: the CPU time per sample (mean, p50, p99, max; ms) and the
share of it spent in refits: the concurrent joint refits of the replay memory and
the opened deformation layer's (each every `refit_every` samples).  Process
CPU time, one BLAS thread, so other jobs on a shared machine stretch it less than wall
time.  `--refits` is where the refits run (the learner's `refits`: in_place, sliced: a
slice per learned sample, process: a worker process); `--clock wall` gives the wall time
a `learn` call holds its caller instead (what an answer on the node's thread waits), the
only fair measure for a worker process.  The refit share is of the refits started (the
slices of a sliced refit are counted in the samples that run them).  Not a test.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/online_cost.py [--samples 1500]
        [--refits {in_place,sliced,process}] [--clock {cpu,wall}]
        [--deformation {encoder,none}] [--velocity]
"""

import argparse
import sys
import time

from kdecomp_ros.core import online
from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.online import OnlineLearner
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.experiments.motion import Motion, motion_stream
import numpy as np
from threadpoolctl import threadpool_limits

GRID = {'psom': '5', 'trig': '3'}
MODES = ('concurrent', 'n2_only')


def measure(robot, learner: str, mode: str, samples: int, refits: str, clock,
            deformation: str = 'encoder', velocity: bool = False) -> dict:
    """Learn `samples` trajectory samples; return the per-sample times (s) and refits'."""
    decomp = make_decomposition(learner, robot.joint_names, robot.lower, robot.upper,
                                GRID[learner])
    fit_offline(decomp, SimulatedArm(robot))
    state = OnlineLearner(decomp, refits=refits)
    q, _ = motion_stream(Motion('trajectory'), robot, samples, np.random.default_rng(0))
    seen = robot.with_encoder_offset(np.radians(5.0)) if deformation == 'encoder' else robot
    T = seen.fk(q)
    # The joints' velocity at each sample, as a live session's pairing gives it.
    rates = np.gradient(q, Motion('trajectory').stamps(samples), axis=0) if velocity else None
    refits = []

    def timed(refit):
        def run(chains):
            start = clock()
            refit(chains)
            refits.append(clock() - start)
        return run

    # The replay memory's joint refits and the opened deformation layer's refits.
    state._refit, state._refit_layer = timed(state._refit), timed(state._refit_layer)
    times = np.empty(samples)
    for k in range(samples):
        start = clock()
        state.learn(q[k], T[k], mode, velocity=None if rates is None else rates[k])
        times[k] = clock() - start
    return {'times': times, 'refit_s': float(np.sum(refits)), 'refits': len(refits)}


def main(argv=None) -> int:
    """Print one Markdown row per learner and mode."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--samples', type=int, default=1500)
    parser.add_argument('--refits', choices=tuple(online.REFITS), default='in_place',
                        help='where the concurrent refits run')
    parser.add_argument('--clock', choices=('cpu', 'wall'), default='cpu',
                        help='process CPU time (default) or wall time per learn call')
    parser.add_argument('--deformation', choices=('encoder', 'none'), default='encoder',
                        help='encoders +5 deg (default), or the intact robot')
    parser.add_argument('--velocity', action='store_true',
                        help="give each sample the joints' velocity, as the learner node does")
    args = parser.parse_args(argv)
    clock = time.process_time if args.clock == 'cpu' else time.perf_counter
    if args.samples < 1:
        parser.error('--samples must be positive')
    robot = load_robot('paper5')
    what = (f'{"CPU" if args.clock == "cpu" else "wall time"} per learn call, refits '
            f'{args.refits}')
    seen = 'encoders +5 deg' if args.deformation == 'encoder' else 'intact'
    rates = " with the joints' velocity," if args.velocity else ''
    print(f'## Online learning, {what}: paper5, {seen}, trajectory,{rates} '
          f'{args.samples} samples (Gauss-Newton refits up to '
          f'{online._GAUSS_NEWTON_MAX} weights)')
    print('| learner | mode | mean ms | p50 ms | p99 ms | max ms | refits | refit share |')
    print('|---|---|---:|---:|---:|---:|---:|---:|')
    with threadpool_limits(1):
        for learner in GRID:
            for mode in MODES:
                r = measure(robot, learner, mode, args.samples, args.refits, clock,
                            args.deformation, args.velocity)
                t = r['times'] * 1e3
                share = r['refit_s'] / max(float(np.sum(r['times'])), 1e-12)
                print(f'| {learner} | {mode} | {t.mean():.3f} | {np.percentile(t, 50):.3f} | '
                      f'{np.percentile(t, 99):.3f} | {t.max():.1f} | {r["refits"]} | '
                      f'{100 * share:.0f} % |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
