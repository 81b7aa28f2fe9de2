"""`kdecomp fit`: offline learning (Algorithms 1-2) and the test-set error."""

import argparse
from pathlib import Path

from .common import (add_experiment_options, add_robot_arguments, chain_split, load_cli_robot,
                     non_negative_float, positive_int, print_result)
from ..contract import ERROR_KEYS
from ..core.factory import LEARNER_TYPES
from ..core.grid import SPACINGS
from ..core.robot import RobotFileError
from ..experiments.dh_calibration import load_truth
from ..experiments.fit_adapt import fit_experiment

NAME = 'fit'
HELP = 'learn a robot offline with one or more chains and report the test-set error'

TABLE_KEYS = ('robot', 'learner', 'chains', 'split', 'grid', 'samples', 'test_size',
              *ERROR_KEYS, 'fit_seconds')


def truth_arg(spec: str):
    """Argparse type: a truth robot (robot YAML, optionally with a deformation block)."""
    try:
        return load_truth(spec)
    except RobotFileError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_arguments(parser) -> None:
    """Options of docs/DESIGN.md's `kdecomp fit`."""
    add_robot_arguments(parser)
    parser.add_argument('--learner', choices=LEARNER_TYPES + ('dh',), default='psom',
                        help='dh: calibrate the DH parameters of --robot (the nominal model)')
    parser.add_argument('--truth', type=truth_arg,
                        help='robot YAML the poses are observed on (default: --robot); may '
                             'hold a deformation block (tool_rotation, coupling)')
    parser.add_argument('--ridge', type=non_negative_float,
                        help='trig ridge strength relative to the mean eigenvalue '
                             '(default: generalised cross-validation)')
    parser.add_argument('--grid', required=True,
                        help='nodes per joint: an int, or a comma list with one per joint')
    parser.add_argument('--chains', type=positive_int, default=2,
                        help='number of chains (1 = single network baseline)')
    parser.add_argument('--split', help='explicit chain lengths, e.g. 4,4 (overrides --chains)')
    parser.add_argument('--spacing', choices=SPACINGS, default='chebyshev')
    parser.add_argument('--components', type=positive_int,
                        help='GMM components (default: samples / 16, at most 128)')
    parser.add_argument('--noise-position-mm', type=non_negative_float, default=0.0)
    parser.add_argument('--noise-orientation-deg', type=non_negative_float, default=0.0)
    parser.add_argument('--save', metavar='MODEL', type=Path,
                        help='write the trained model (.npz) for the learner node model_path')
    add_experiment_options(parser)


def run(args) -> int:
    """Fit and print the result."""
    args.robot = load_cli_robot(args, args.learner)
    split = chain_split(args)
    result = fit_experiment(
        args.robot, learner=args.learner, grid=args.grid, chains=args.chains, split=split,
        spacing=args.spacing, components=args.components,
        noise_position_mm=args.noise_position_mm,
        noise_orientation_deg=args.noise_orientation_deg, test_size=args.test_size,
        seed=args.seed, truth=args.truth, ridge=args.ridge, save=args.save)
    print_result(result, args.json, TABLE_KEYS)
    return 0
