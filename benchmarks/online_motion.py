"""
Online learning on trajectory data never diverges: the long runs of issue 11.

Usage: .venv/bin/python benchmarks/online_motion.py [--samples 100000] [--robots paper5 ...]
       [--learners psom trig] [--stamps 4 -4] [--deformations none tool:0.1 encoder:5]
       [--modes concurrent n2_only n1_only] [--motion trajectory|random]
       [--deformation-layer on|off] [--psom-grid 5]

For each robot, learner, deformation (intact, tool +0.1 m, encoders +5 deg), mode
(concurrent, n2_only, n1_only) and stamp error, runs `adapt_experiment` on a trajectory (a
new random target every 1.5 s, 1 rad/s per joint, 117 Hz) with 0.2 mm / 0.05 deg pose
noise, evaluating every 1000 samples, and prints one Markdown row: the error at the start
of adaptation, the worst and the final evaluation, the bound of the issue (max(2x start,
start + 0.5 mm)), whether every evaluation was finite and within it, the refused updates
and the adaptations reverted (worse than none: held after).  `--motion random --stamps 0`
gives the i.i.d. figures the issue compares with.  `--psom-grid` sets the PSOM's nodes per
joint (an int, or one per joint: '8,7,7,7,6,11'), 5 by default as in the issue; trig keeps
grid 3.  Seeded; nothing is asserted (test/test_online_motion.py runs 20,000).
"""

import argparse
import math
import sys
import time

from kdecomp_ros.core.robot import load_robot
from kdecomp_ros.experiments.fit_adapt import adapt_experiment
from kdecomp_ros.experiments.motion import Motion, MOTIONS

GRID = {'psom': '5', 'trig': '3'}
DEFORMATIONS = ('none', 'tool:0.1', 'encoder:5')
MODES = ('concurrent', 'n2_only', 'n1_only')
NOISE = {'noise_position_mm': 0.2, 'noise_orientation_deg': 0.05}


def run_one(robot, learner: str, deformation: str, mode: str, samples: int,
            motion: Motion, layer: bool = True, grid: str = GRID['psom']) -> dict:
    """One long run (`layer`: with the deformation layer, `grid`: PSOM's); the row's numbers."""
    start = time.perf_counter()
    result = adapt_experiment(robot, deformation, mode, samples,
                              grid=grid if learner == 'psom' else GRID[learner],
                              learner=learner, eval_every=1000, test_size=500,
                              motion=motion, online={'deformation_layer': layer}, **NOISE)
    errors = [e for _, e in result['curve']]
    first = errors[0]
    bound = max(2.0 * first, first + 0.5)
    finite = all(math.isfinite(e) for e in errors)
    return {'start': first, 'worst': max(errors[1:]), 'final': errors[-1], 'bound': bound,
            'ok': finite and max(errors[1:]) <= bound,
            'refused': result['updates_refused'],
            'reverted': result['adaptations_reverted'], 'seconds': time.perf_counter() - start}


def main(argv=None) -> int:
    """Run the grid of long runs and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--samples', type=int, default=100000)
    parser.add_argument('--robots', nargs='+', default=['paper5', 'paper8', 'ur5', 'puma560'])
    parser.add_argument('--learners', nargs='+', default=['psom', 'trig'])
    parser.add_argument('--stamps', nargs='+', type=float, default=[4.0, -4.0])
    parser.add_argument('--deformations', nargs='+', default=list(DEFORMATIONS))
    parser.add_argument('--modes', nargs='+', default=list(MODES), choices=MODES)
    parser.add_argument('--motion', default='trajectory', choices=MOTIONS)
    parser.add_argument('--deformation-layer', choices=('on', 'off'), default='on',
                        help='n2_only / n1_only: core.deformation_layer (the default) or '
                             'the weights alone')
    parser.add_argument('--psom-grid', default=GRID['psom'],
                        help='PSOM nodes per joint: an int or a comma list, one per joint')
    args = parser.parse_args(argv)
    try:
        motions = [Motion(args.motion, stamp_error_ms=stamp) for stamp in args.stamps]
    except ValueError as exc:
        parser.error(str(exc))
    print(f'{args.samples} {args.motion} samples, 0.2 mm / 0.05 deg noise, PSOM grid '
          f'{args.psom_grid}, mean error in mm')
    print('| robot | learner | deformation | mode | stamp ms | start | worst | final | bound '
          '| ok | refused | reverted | s |')
    print('|' + '---|' * 13)
    failures = 0
    for name in args.robots:
        robot = load_robot(name)
        for learner in args.learners:
            for deformation in args.deformations:
                for mode in args.modes:
                    for motion in motions:
                        r = run_one(robot, learner, deformation, mode, args.samples, motion,
                                    args.deformation_layer == 'on', args.psom_grid)
                        failures += not r['ok']
                        print(f'| {name} | {learner} | {deformation} | {mode} | '
                              f'{motion.stamp_error_ms:+g} | '
                              f'{r["start"]:.3g} | {r["worst"]:.3g} | {r["final"]:.3g} | '
                              f'{r["bound"]:.3g} | {"yes" if r["ok"] else "NO"} | '
                              f'{r["refused"]} | {r["reverted"]} | {r["seconds"]:.0f} |',
                              flush=True)
    print(f'{failures} runs outside the bound', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
