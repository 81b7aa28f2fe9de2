"""Docstring check with ament_pep257 (pydocstyle with ament's convention)."""

import os

from ament_pep257.main import main
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXCLUDES = [os.path.join(ROOT, d) for d in ('.venv', 'build', 'install', 'log', 'demo_output')]


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=[ROOT, os.path.join(ROOT, 'test'), '--exclude', *EXCLUDES])
    assert rc == 0, 'Found code style errors / warnings'
