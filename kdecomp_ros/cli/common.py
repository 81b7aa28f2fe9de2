"""Argument types and output helpers shared by the verbs."""

import argparse
import json
import math
from pathlib import Path

from ..calibration.description import check_learner, require_ranges
from ..core.decomposition import parse_split
from ..core.robot import load_robot, RobotFileError
from ..core.urdf_chain import UrdfChain
from ..errors import user_file_error, UserInputError

__all__ = ['add_experiment_options', 'add_robot_arguments', 'chain_split', 'load_cli_robot',
           'non_negative_float', 'output_dir', 'positive_float', 'positive_int', 'print_result']


def float_list(text: str) -> list:
    """Parse a comma list of finite floats (an argparse type)."""
    try:
        values = [float(v) for v in text.split(',')]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a comma list of numbers, got {text!r}') \
            from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f'expected finite numbers, got {text!r}')
    return values


def add_robot_arguments(parser) -> None:
    """Add --robot and the URDF chain options (--base-link, --tip-link, the workspace)."""
    parser.add_argument('--robot', required=True,
                        help='preset name (paper5, ur5, ur5_urdf, ...), robot YAML or URDF path')
    parser.add_argument('--base-link', help='URDF only: first link of the chain (default: root)')
    parser.add_argument('--tip-link',
                        help='URDF only: last link of the chain (default: the only tip)')
    parser.add_argument('--joint-lower', type=float_list,
                        help='URDF only: calibration workspace, one value per chain joint '
                             '(default: the URDF limits; needed for continuous joints)')
    parser.add_argument('--joint-upper', type=float_list, help='URDF only: see --joint-lower')


def load_cli_robot(args, learner: str):
    """Load `args.robot` with the chain options, checked for `learner`; raise a clear error."""
    robot = load_robot(args.robot, args.base_link, args.tip_link)
    workspace = args.joint_lower is not None or args.joint_upper is not None
    if not isinstance(robot, UrdfChain):
        if workspace:
            raise RobotFileError(f'{args.robot}: --joint-lower/--joint-upper apply to URDF '
                                 'robots only')
        return robot
    if workspace:
        if args.joint_lower is None or args.joint_upper is None:
            raise RobotFileError('give both --joint-lower and --joint-upper')
        robot = robot.with_workspace(args.joint_lower, args.joint_upper)
    require_ranges(robot)
    check_learner(robot, learner)
    return robot


def _checked_number(text: str, parse, ok, expected: str):
    """Parse `text` with `parse` and accept it if `ok(value)`; else an argparse error."""
    try:
        value = parse(text)
    except ValueError:
        value = None
    if value is None or not ok(value):
        raise argparse.ArgumentTypeError(f'expected {expected}, got {text!r}')
    return value


def positive_int(text: str) -> int:
    """Parse an int >= 1 (an argparse type)."""
    return _checked_number(text, int, lambda v: v >= 1, 'a positive integer')


def non_negative_float(text: str) -> float:
    """Parse a finite float >= 0 (an argparse type)."""
    return _checked_number(text, float, lambda v: math.isfinite(v) and v >= 0,
                           'a number >= 0')


def positive_float(text: str) -> float:
    """Parse a finite float > 0 (an argparse type)."""
    return _checked_number(text, float, lambda v: math.isfinite(v) and v > 0, 'a number > 0')


def add_experiment_options(parser) -> None:
    """Add the options every experiment verb shares: test-set size, seed, JSON output."""
    parser.add_argument('--test-size', type=positive_int, default=1000)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--json', action='store_true', help='print one JSON object')


def print_result(result: dict, as_json: bool, keys) -> None:
    """One JSON object on stdout, or an aligned key/value table."""
    if as_json:
        print(json.dumps(result))
        return
    width = max(len(k) for k in keys)
    for key in keys:
        value = result[key]
        text = f'{value:.4g}' if isinstance(value, float) else str(value)
        print(f'{key:<{width}}  {text}')


def chain_split(args):
    """Return the explicit `--split` chain lengths, or None to split `--chains` by the rule."""
    if args.split:
        try:
            return parse_split(args.split, args.robot.n)
        except ValueError as exc:
            raise UserInputError(f'--split: {exc}') from None
    if args.chains > args.robot.n:
        raise UserInputError(f'--chains {args.chains}: the robot has only {args.robot.n} joints')
    return None


def output_dir(path) -> Path:
    """Create the output directory the user named (and parents); a UserFileError if it fails."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise user_file_error(path, exc, 'create the output directory') from None
    return path
