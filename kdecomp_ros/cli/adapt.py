"""`kdecomp adapt`: online adaptation after a deformation (Section V-B)."""

import argparse

from .common import (add_experiment_options, add_robot_arguments, chain_split, load_cli_robot,
                     non_negative_float, positive_float, positive_int, print_result)
from ..contract import ERROR_KEYS
from ..core.training import MODES
from ..errors import UserInputError
from ..experiments.fit_adapt import adapt_experiment, parse_deformation
from ..experiments.motion import Motion, MOTIONS

NAME = 'adapt'
HELP = 'learn offline on the intact robot, deform it, then adapt online and report the curve'

TABLE_KEYS = ('robot', 'learner', 'chains', 'split', 'grid', 'deformation', 'mode',
              'offline_samples', 'samples', 'test_size', *ERROR_KEYS, 'fit_seconds', 'motion')


def _deformation(text: str) -> str:
    try:
        parse_deformation(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def add_arguments(parser) -> None:
    """Options of docs/DESIGN.md's `kdecomp adapt`."""
    add_robot_arguments(parser)
    parser.add_argument('--deformation', required=True, type=_deformation,
                        help='tool:X_M (extend the last link by X m), encoder:DEG, link:X_M '
                             '(every link X m longer) or none')
    parser.add_argument('--mode', required=True, choices=[m for m in MODES if m != 'frozen'])
    parser.add_argument('--samples', required=True, type=positive_int)
    parser.add_argument('--chains', type=positive_int, default=2)
    parser.add_argument('--split', help='explicit chain lengths (overrides --chains)')
    parser.add_argument('--grid', default='5', help='offline grid: int or comma list')
    parser.add_argument('--learner', choices=('psom', 'trig'), default='psom')
    parser.add_argument('--motion', choices=MOTIONS, default='random',
                        help='online stream: i.i.d. random configurations or a trajectory '
                             '(a new random target every --segment-s)')
    for flag, default, text in (('--segment-s', 1.5, 'seconds between targets'),
                                ('--joint-speed', 1.0, 'speed of each joint, rad/s'),
                                ('--sample-hz', 117.0, 'pose samples per second')):
        parser.add_argument(flag, type=positive_float, default=default,
                            help=f'trajectory: {text}')
    parser.add_argument('--stamp-error-ms', type=float, default=0.0,
                        help='trajectory: each pose is paired with the joint state this many '
                             'ms earlier (negative: later)')
    for flag, unit in (('--noise-position-mm', 'mm'), ('--noise-orientation-deg', 'deg')):
        parser.add_argument(flag, type=non_negative_float, default=0.0,
                            help=f'pose noise of the online samples, {unit} per axis')
    parser.add_argument('--refits', choices=('in_place', 'sliced'), default='in_place',
                        help='concurrent refits: whole, in place, or a slice per sample on '
                             'a copy (the learner node default)')
    parser.add_argument('--deformation-layer', choices=('on', 'off'), default='on',
                        help='n2_only / n1_only: estimate rigid transforms at the chain ends '
                             'and joint offsets beside the weights (core.deformation_layer, '
                             'the learner node default); off: the weights alone, as in the '
                             'paper')
    parser.add_argument('--eval-every', type=positive_int,
                        help='test-set evaluation interval in samples (default samples/50)')
    add_experiment_options(parser)


def run(args) -> int:
    """Adapt and print the result (with the learning curve)."""
    args.robot = load_cli_robot(args, args.learner)
    split = chain_split(args)
    try:
        motion = Motion(args.motion, args.segment_s, args.joint_speed, args.sample_hz,
                        args.stamp_error_ms)
    except ValueError as exc:          # options that do not go together, or not finite
        raise UserInputError(str(exc)) from None
    result = adapt_experiment(
        args.robot, args.deformation, mode=args.mode, samples=args.samples,
        chains=args.chains, split=split, grid=args.grid, eval_every=args.eval_every,
        test_size=args.test_size, seed=args.seed, learner=args.learner, motion=motion,
        noise_position_mm=args.noise_position_mm,
        noise_orientation_deg=args.noise_orientation_deg,
        online={'refits': args.refits, 'deformation_layer': args.deformation_layer == 'on'})
    print_result(result, args.json, TABLE_KEYS)
    if not args.json:
        print('curve (samples, mean_mm): ' + ', '.join(f'{s}:{e:.3g}' for s, e in result['curve']))
    return 0
