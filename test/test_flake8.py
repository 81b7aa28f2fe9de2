"""Code style check with ament_flake8 (ament's flake8 config: line length 99, single quotes)."""

import os

from ament_flake8.main import main_with_errors
import pytest

# The repository root is the package root; lint it whatever the working directory is.
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# ament_flake8 skips folders whose name starts with '.' or '_' (.venv, .git, __pycache__) and
# folders holding AMENT_IGNORE, but not colcon's output folders when colcon runs in the root.
EXCLUDES = [os.path.join(ROOT, d) for d in ('.venv', 'build', 'install', 'log', 'demo_output')]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=[ROOT, '--exclude', *EXCLUDES])
    assert rc == 0, \
        'Found %d code style errors / warnings:\n' % len(errors) + \
        '\n'.join(errors)
