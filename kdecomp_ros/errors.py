"""
Errors in what the user gave: the only errors reported as one line instead of a traceback.

A node that cannot start because of one of them logs `cannot start: <message>` and exits
with status 1 (ros/spin.run_node); the `kdecomp` CLI prints `kdecomp: error: <message>` and
exits with status 2 (cli/main.py).  Every other exception, an internal ValueError or OSError
from numpy, scipy or a bug included, keeps its traceback: it is ours to fix, not the user's.

UserInputError derives from ValueError so code that validates with `except ValueError`
(argparse types, parameter converters) keeps working.
"""

from os import PathLike
from typing import Union

__all__ = ['BagFileError', 'UserFileError', 'UserInputError', 'user_file_error']


class UserInputError(ValueError):
    """Base of every user-input error: a parameter, robot file, model file, bag, or path."""


class BagFileError(UserInputError):
    """A rosbag2 bag the user named cannot be read, analysed, recovered or written."""


class UserFileError(UserInputError):
    """A file or directory the user named is missing, unreadable or cannot be written."""


def user_file_error(path: Union[str, PathLike], exc: OSError, action: str) -> UserFileError:
    """Return the UserFileError for an OSError met while `action`-ing a path the user named."""
    reason = exc.strerror or str(exc)
    return UserFileError(f'{path}: cannot {action}: {reason}')
