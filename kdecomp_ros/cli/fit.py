"""`kdecomp fit`: offline learning (Algorithms 1-2) and the test-set error."""

import argparse
from pathlib import Path
import sys
import tempfile

from .common import (add_experiment_options, add_robot_arguments, chain_split, load_cli_robot,
                     non_negative_float, positive_float, positive_int, print_result)
from ..contract import ERROR_KEYS
from ..core.factory import LEARNER_TYPES
from ..core.grid import SPACINGS
from ..core.robot import RobotFileError
from ..errors import UserInputError
from ..experiments.bag_fit import BAG_LEARNERS, fit_bag
from ..experiments.bag_psom import learner_settling
from ..experiments.dh_calibration import load_truth
from ..experiments.fit_adapt import fit_experiment
from ..recording.recover import needs_recovery, recover

NAME = 'fit'
HELP = 'learn a robot offline with one or more chains and report the test-set error'

TABLE_KEYS = ('robot', 'learner', 'chains', 'split', 'grid', 'samples', 'test_size',
              *ERROR_KEYS, 'fit_seconds')
BAG_TABLE_KEYS = (*TABLE_KEYS[:-1], 'pairs', 'pose_time_offset_ms', 'fit_seconds')


def truth_arg(spec: str):
    """Argparse type: a truth robot (robot YAML, optionally with a deformation block)."""
    try:
        return load_truth(spec)
    except RobotFileError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_arguments(parser) -> None:
    """Options of docs/DESIGN.md's `kdecomp fit`."""
    add_robot_arguments(parser)
    parser.add_argument('--learner', choices=LEARNER_TYPES + ('dh',),
                        help='default psom (with --bag: trig); dh: calibrate the DH '
                             'parameters of --robot (the nominal model)')
    parser.add_argument('--truth', type=truth_arg,
                        help='robot YAML the poses are observed on (default: --robot); may '
                             'hold a deformation block (tool_rotation, coupling)')
    parser.add_argument('--ridge', type=non_negative_float,
                        help='trig ridge strength relative to the mean eigenvalue '
                             '(default: generalised cross-validation)')
    parser.add_argument('--grid',
                        help='nodes per joint: an int, or a comma list with one per joint '
                             '(required without --bag; trig from a bag: default 3)')
    parser.add_argument('--chains', type=positive_int, default=2,
                        help='number of chains (1 = single network baseline)')
    parser.add_argument('--split', help='explicit chain lengths, e.g. 4,4 (overrides --chains)')
    parser.add_argument('--spacing', choices=SPACINGS, default='chebyshev')
    parser.add_argument('--components', type=positive_int,
                        help='GMM components (default: samples / 16, at most 128)')
    parser.add_argument('--noise-position-mm', type=non_negative_float)
    parser.add_argument('--noise-orientation-deg', type=non_negative_float)
    parser.add_argument('--bag', metavar='BAG_DIR', type=Path,
                        help='calibrate from a recorded bag (joint_states + end_effector_pose) '
                             'instead of a simulated robot; learners trig, psom, dh')
    parser.add_argument('--holdout', type=holdout_fraction, default=0.2,
                        help='--bag: fraction of the run held out for the error, by time blocks')
    parser.add_argument('--pose-time-offset', type=float, metavar='MS',
                        help='--bag: lag of the pose stamps behind their capture, ms '
                             '(default: estimated)')
    parser.add_argument('--start', type=non_negative_float, metavar='SEC',
                        help='--bag: use the messages from SEC after the start of the bag (the '
                             'times of kdecomp analyze), e.g. one segment of a run')
    parser.add_argument('--end', type=non_negative_float, metavar='SEC',
                        help='--bag: use the messages up to SEC after the start of the bag')
    parser.add_argument('--max-joint-speed', type=positive_float, metavar='RAD_S',
                        help='--bag: max_joint_speed of the learner: faster joint states are '
                             'refused as glitches when pairing (default: the learner default)')
    parser.add_argument('--settle-tolerance', type=positive_float, metavar='RAD',
                        help='--bag --learner psom: the settle_tolerance the learner ran its '
                             'offline phase with (default: the learner default)')
    parser.add_argument('--save', metavar='MODEL', type=Path,
                        help='write the trained model (.npz) for the learner node model_path')
    add_experiment_options(parser)
    # None: not given (refused with --bag); the simulated experiment's defaults are in run.
    parser.set_defaults(test_size=None)


def holdout_fraction(text: str) -> float:
    """Argparse type: a fraction in (0, 1)."""
    value = non_negative_float(text)
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f'expected a fraction between 0 and 1, got {text!r}')
    return value


def _run_bag(args) -> int:
    """Calibrate from the bag (recovered first if its recorder was killed)."""
    given = [option for option, value in (('--truth', args.truth),
                                          ('--noise-position-mm', args.noise_position_mm),
                                          ('--noise-orientation-deg',
                                           args.noise_orientation_deg),
                                          ('--test-size', args.test_size)) if value is not None]
    if given:
        raise UserInputError(f'{", ".join(given)}: not used with --bag (the bag holds the '
                             'poses; the error is measured on its held-out pairs)')
    if args.learner not in BAG_LEARNERS:
        raise UserInputError(f'--learner {args.learner} with --bag: use one of '
                             f'{", ".join(BAG_LEARNERS)}')
    offset = None if args.pose_time_offset is None else args.pose_time_offset / 1000.0
    settle = None if args.settle_tolerance is None else learner_settling(args.settle_tolerance)
    options = {'learner': args.learner, 'holdout': args.holdout, 'pose_time_offset': offset,
               'grid': args.grid, 'chains': args.chains, 'split': chain_split(args),
               'ridge': args.ridge, 'save': args.save, 'spacing': args.spacing,
               'settle': settle, 'start': args.start, 'end': args.end,
               'max_joint_speed': args.max_joint_speed}
    if not needs_recovery(args.bag):
        result = fit_bag(args.bag, args.robot, **options)
    else:
        # A finalised copy only for this fit: the user's bag stays as it is.
        with tempfile.TemporaryDirectory(prefix='kdecomp_recovered_') as tmp:
            report = recover(args.bag, Path(tmp) / 'bag')
            print(f'{args.bag} was not finalised (recorder killed?): recovered '
                  f'{report.messages} messages', file=sys.stderr)
            result = fit_bag(Path(tmp) / 'bag', args.robot, **options)
    print_result(result, args.json, BAG_TABLE_KEYS)
    return 0


def run(args) -> int:
    """Fit and print the result."""
    if args.learner is None:
        args.learner = 'psom' if args.bag is None else 'trig'
    args.robot = load_cli_robot(args, args.learner)
    if args.bag is not None:
        if args.start is not None and args.end is not None and not args.start < args.end:
            raise UserInputError(f'--start {args.start:g} must be before --end {args.end:g}')
        return _run_bag(args)
    bag_only = [option for option, value in (('--start', args.start), ('--end', args.end),
                                             ('--max-joint-speed', args.max_joint_speed),
                                             ('--settle-tolerance', args.settle_tolerance))
                if value is not None]
    if bag_only:
        raise UserInputError(f'{", ".join(bag_only)}: only with --bag')
    if args.grid is None:
        raise UserInputError('--grid is required (unless --bag)')
    split = chain_split(args)
    result = fit_experiment(
        args.robot, learner=args.learner, grid=args.grid, chains=args.chains, split=split,
        spacing=args.spacing, components=args.components,
        noise_position_mm=args.noise_position_mm or 0.0,
        noise_orientation_deg=args.noise_orientation_deg or 0.0,
        test_size=args.test_size or 1000, seed=args.seed, truth=args.truth, ridge=args.ridge,
        save=args.save)
    print_result(result, args.json, TABLE_KEYS)
    return 0
