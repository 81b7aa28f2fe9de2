"""
Learned FK speed: a batch of 1000 against analytic DH FK, and one configuration at a time.

The one-configuration figures are what every answer on `~/predicted_pose` costs: one PSOM
chain, and the whole decomposition (chains + Gram-Schmidt + composition), for PSOM and
trig.  The cached basis of PSOM (reused when a prediction is followed by learning at the
same input) is cleared before each call, so every call evaluates.  Rounds of all
measurements are interleaved and the fastest round of each is printed: the one least
stretched by other processes on a shared machine (medians moved by 2-5x between runs at a
load average of 10 on 2 cores).  Not a test.

    .venv/bin/python benchmarks/fk_speed.py [--rounds 15]
"""

import argparse
import sys
import time

from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
import numpy as np

SINGLES = 200           # configurations per one-at-a-time round


def _forget(decomp) -> None:
    for chain in decomp.chains:
        if hasattr(chain, '_last_basis'):
            chain._last_basis = (None, None, None)


def main() -> int:
    """Print the fastest rounds and the ratio learned / analytic."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rounds', type=int, default=15)
    args = parser.parse_args()
    robot = load_robot('paper8')
    q = robot.random_configurations(1000, np.random.default_rng(0))
    models = {}
    for kind in ('psom', 'trig'):
        models[kind] = make_decomposition(kind, robot.joint_names, robot.lower, robot.upper, 5)
        fit_offline(models[kind], SimulatedArm(robot))
    psom = models['psom']
    chain, first = psom.chains[0], psom.slices[0]

    def one_chain():
        for row in q[:SINGLES]:
            chain._last_basis = (None, None, None)
            chain.predict(row[None, first])

    def one_model(model):
        def run():
            for row in q[:SINGLES]:
                _forget(model)
                model.predict(row[None])
        return run

    cases = {'analytic DH FK, batch of 1000 (ms)': (lambda: robot.fk(q), 1e3),
             'PSOM decomposition, batch of 1000 (ms)': (lambda: psom.predict(q), 1e3),
             'one PSOM chain (4 joints, 625 nodes), one configuration (us)':
                 (one_chain, 1e6 / SINGLES),
             'PSOM decomposition (2 chains), one configuration (us)':
                 (one_model(psom), 1e6 / SINGLES),
             'trig decomposition (2 chains), one configuration (us)':
                 (one_model(models['trig']), 1e6 / SINGLES)}
    times = {name: [] for name in cases}
    for _ in range(args.rounds):
        for name, (fn, _) in cases.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    fastest = {name: float(np.min(t)) * cases[name][1] for name, t in times.items()}
    for name, value in fastest.items():
        print(f'{name}: {value:.3g}')
    ratio = fastest['PSOM decomposition, batch of 1000 (ms)'] / \
        fastest['analytic DH FK, batch of 1000 (ms)']
    print(f'learned / analytic, batch of 1000: {ratio:.2f}x')
    return 0


if __name__ == '__main__':
    sys.exit(main())
