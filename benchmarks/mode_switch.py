"""
A deformation met in one mode and learned on in another: n2_only, then concurrent.

Usage: .venv/bin/python benchmarks/mode_switch.py [--learners psom trig] [--first 100]
       [--samples 4000] [--encoder-deg 10] [--deformation-layer on|off]

paper5, the offline model of the intact robot; every encoder shifted, then `--first`
trajectory samples learned in n2_only (N2 alone cannot hold an encoder shift in N1) and the
rest in concurrent mode, as the demo switches a moment after each deformation.  Prints the
mean position error (mm) on 300 random configurations after the n2_only samples and after
500, 1000, 2000 and `--samples` in all, and the online learner's shift counters.  No pose
noise, no stamp error.  Seeded; nothing is asserted (test_deformation_layer.py runs 2,000
samples of trig).
"""

import argparse

from kdecomp_ros.core.arm import SimulatedArm
from kdecomp_ros.core.factory import make_decomposition
from kdecomp_ros.core.online import OnlineLearner
from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.core.training import fit_offline
from kdecomp_ros.experiments.motion import Motion, motion_stream
import numpy as np

GRID = {'psom': '5', 'trig': '3'}


def run(learner: str, first: int, samples: int, degrees: float, layer: bool) -> str:
    """One run; returns its Markdown row."""
    robot = load_robot('paper5')
    decomp = make_decomposition(learner, robot.joint_names, robot.lower, robot.upper,
                                GRID[learner])
    fit_offline(decomp, SimulatedArm(robot))
    shifted = robot.with_encoder_offset(np.radians(degrees))
    q, _ = motion_stream(Motion('trajectory'), robot, samples, np.random.default_rng(1))
    T = shifted.fk(q)
    q_test = robot.random_configurations(300, np.random.default_rng(11))
    T_test = shifted.fk(q_test)
    online = OnlineLearner(decomp, deformation_layer=layer)
    marks = {first, samples} | {m for m in (500, 1000, 2000) if m < samples}
    errors = []
    for k in range(samples):
        online.learn(q[k], T[k], 'n2_only' if k < first else 'concurrent')
        if k + 1 in marks:
            error = np.linalg.norm(decomp.predict(q_test)[:, :3, 3] - T_test[:, :3, 3], axis=1)
            errors.append(f'{k + 1}: {1e3 * error.mean():.3g}')
    counters = online.counters
    return (f'| {learner} | {"on" if layer else "off"} | {", ".join(errors)} | '
            f'{counters["shifts"]} | {counters["new_regions"]} | {counters["refits"]} |')


def main(argv=None) -> int:
    """Run the learners and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--learners', nargs='+', default=['psom', 'trig'], choices=GRID)
    parser.add_argument('--first', type=int, default=100)
    parser.add_argument('--samples', type=int, default=4000)
    parser.add_argument('--encoder-deg', type=float, default=10.0)
    parser.add_argument('--deformation-layer', choices=('on', 'off'), default='on')
    args = parser.parse_args(argv)
    if not 0 <= args.first < args.samples:
        parser.error('--first must be in [0, --samples)')
    print(f'paper5, encoders {args.encoder_deg:+g} deg, {args.first} n2_only trajectory '
          f'samples, then concurrent; mean error in mm after N samples')
    print('| learner | layer | error after N | shifts | new regions | refits |')
    print('|---|---|---|---:|---:|---:|')
    for learner in args.learners:
        print(run(learner, args.first, args.samples, args.encoder_deg,
                  args.deformation_layer == 'on'), flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
