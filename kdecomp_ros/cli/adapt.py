"""`kdecomp adapt`: online adaptation after a deformation (Section V-B)."""

from .common import (add_experiment_options, add_robot_arguments, chain_split, load_cli_robot,
                     positive_int, print_result)
from ..contract import ERROR_KEYS
from ..core.training import MODES
from ..experiments.fit_adapt import adapt_experiment, parse_deformation

NAME = 'adapt'
HELP = 'learn offline on the intact robot, deform it, then adapt online and report the curve'

TABLE_KEYS = ('robot', 'learner', 'chains', 'split', 'grid', 'deformation', 'mode',
              'offline_samples', 'samples', 'test_size', *ERROR_KEYS, 'fit_seconds')


def _deformation(text: str) -> str:
    import argparse
    try:
        parse_deformation(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def add_arguments(parser) -> None:
    """Options of docs/DESIGN.md's `kdecomp adapt`."""
    add_robot_arguments(parser)
    parser.add_argument('--deformation', required=True, type=_deformation,
                        help='tool:X_M (extend the last link by X m) or encoder:DEG')
    parser.add_argument('--mode', required=True, choices=[m for m in MODES if m != 'frozen'])
    parser.add_argument('--samples', required=True, type=positive_int)
    parser.add_argument('--chains', type=positive_int, default=2)
    parser.add_argument('--split', help='explicit chain lengths (overrides --chains)')
    parser.add_argument('--grid', default='5', help='offline grid: int or comma list')
    parser.add_argument('--learner', choices=('psom', 'trig'), default='psom')
    parser.add_argument('--eval-every', type=positive_int,
                        help='test-set evaluation interval in samples (default samples/50)')
    add_experiment_options(parser)


def run(args) -> int:
    """Adapt and print the result (with the learning curve)."""
    args.robot = load_cli_robot(args, args.learner)
    split = chain_split(args)
    result = adapt_experiment(
        args.robot, args.deformation, mode=args.mode, samples=args.samples,
        chains=args.chains, split=split, grid=args.grid, eval_every=args.eval_every,
        test_size=args.test_size, seed=args.seed, learner=args.learner)
    print_result(result, args.json, TABLE_KEYS)
    if not args.json:
        print('curve (samples, mean_mm): ' + ', '.join(f'{s}:{e:.3g}' for s, e in result['curve']))
    return 0
