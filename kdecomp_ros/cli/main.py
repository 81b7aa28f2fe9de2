"""Entry point of `kdecomp`: builds the verb parsers and turns bad input into exit 2."""

import argparse
import sys
from typing import List, Optional

from . import adapt, analyze, demo, evaluate, fit, reproduce
from ..errors import UserInputError

# Each verb module provides NAME, HELP, add_arguments(parser) and run(args) -> int.
VERBS = [fit, adapt, reproduce, demo, analyze, evaluate]


class UsageError(Exception):
    """A bad argument or input file: reported as one line on stderr, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, not usage text plus a line."""

    def error(self, message):
        raise UsageError(f'{self.prog}: {message}')


def build_parser() -> argparse.ArgumentParser:
    """Build the full `kdecomp` parser with every verb."""
    parser = _Parser(prog='kdecomp', description='Kinematics decomposition experiments.')
    sub = parser.add_subparsers(dest='verb', required=True, parser_class=_Parser)
    for verb in VERBS:
        verb_parser = sub.add_parser(verb.NAME, help=verb.HELP, description=verb.HELP)
        verb.add_arguments(verb_parser)
        verb_parser.set_defaults(run=verb.run)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """
    Run one verb; usage and user-input errors print one line on stderr and return 2.

    Only argparse errors and UserInputError (kdecomp_ros/errors.py: a bad robot file, grid,
    bag, path, ...) are the user's; anything else raises on, with its traceback.
    """
    try:
        args = build_parser().parse_args(argv)
        return args.run(args)
    except UsageError as exc:
        print(exc, file=sys.stderr)
        return 2
    except UserInputError as exc:
        print(f'kdecomp: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
