"""Argument types and output helpers shared by the verbs."""

import argparse
import json
import math
from pathlib import Path

from ..core.decomposition import parse_split
from ..core.robot import load_robot, Robot, RobotFileError
from ..errors import user_file_error, UserInputError

__all__ = ['add_experiment_options', 'chain_split', 'non_negative_float', 'output_dir',
           'positive_int', 'print_result', 'robot_arg']


def robot_arg(spec: str) -> Robot:
    """Load a robot from a preset name or a YAML path (an argparse type)."""
    try:
        return load_robot(spec)
    except RobotFileError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def positive_int(text: str) -> int:
    """Parse an int >= 1 (an argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a positive integer, got {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'expected a positive integer, got {text!r}')
    return value


def non_negative_float(text: str) -> float:
    """Parse a finite float >= 0 (an argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number >= 0, got {text!r}') from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f'expected a number >= 0, got {text!r}')
    return value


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
