"""
Wall time of one joint Gauss-Newton refit of the replay memory (concurrent learning).

paper5 PSOM grid 5 (1800 weights), trained offline, refitted to 500 random samples of the
robot after a 0.08 rad encoder shift (core.joint_refit.gauss_newton_steps, as a refit of
core.online does every 50 pairs): whole and in slices, on one and two BLAS threads.
Printed per setting: the wall time of each of `--rounds` refits (ms), and for the sliced
refit the number of slices and the longest slice (the longest a learned pair holds the
learner's thread).  Not a test: the machine is shared.

    .venv/bin/python benchmarks/refit_cost.py [--rounds 3]
"""

import argparse
import copy
import time

from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.joint_refit import advance, gauss_newton_steps
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
import numpy as np
from threadpoolctl import threadpool_limits


def timed(decomp, q, T, ridge, sliced: bool):
    """Run one refit; return (wall s, slices, longest slice s)."""
    steps = gauss_newton_steps(decomp, q, T, [0, 1], ridge, sliced=sliced)
    slices, longest, start, done = 0, 0.0, time.perf_counter(), False
    while not done:
        begin = time.perf_counter()
        done, _ = advance(steps)
        slices, longest = slices + 1, max(longest, time.perf_counter() - begin)
    return time.perf_counter() - start, slices, longest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rounds', type=int, default=3)
    args = parser.parse_args()
    robot = load_robot('paper5')
    trained = make_decomposition('psom', robot.joint_names, robot.lower, robot.upper, '5')
    fit_offline(trained, SimulatedArm(robot))
    q = robot.random_configurations(500, np.random.default_rng(0))
    T = robot.with_encoder_offset(0.08).fk(q)
    ridge = [np.full(len(c.weights.reshape(-1, 12)), 1e-3) for c in trained.chains]
    print('| BLAS threads | refit | wall ms per refit | slices | longest slice ms |')
    print('|---:|---|---|---:|---:|')
    for threads in (1, 2):
        with threadpool_limits(threads, user_api='blas'):
            for sliced in (False, True):
                runs = [timed(copy.deepcopy(trained), q, T, ridge, sliced)
                        for _ in range(args.rounds)]
                walls = ', '.join(f'{1e3 * r[0]:.0f}' for r in runs)
                print(f'| {threads} | {"sliced" if sliced else "whole"} | {walls} | '
                      f'{runs[0][1]} | {1e3 * max(r[2] for r in runs):.1f} |')


if __name__ == '__main__':
    main()
