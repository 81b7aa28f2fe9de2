"""The layering rules: ROS-free layers load no ROS module; no node imports another node."""

import ast
from pathlib import Path
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[1]
NODES = sorted((REPO / 'kdecomp_ros' / 'nodes').glob('[!_]*.py'))


@pytest.mark.parametrize('module', ['kdecomp_ros.contract', 'kdecomp_ros.calibration.session',
                                    'kdecomp_ros.calibration.bag_test_set',
                                    'kdecomp_ros.calibration.bag_pairs',
                                    'kdecomp_ros.calibration.description',
                                    'kdecomp_ros.experiments.bag_fit'])
def test_ros_free_layers_load_no_ros_module(module):
    code = (f'import sys, {module}\n'
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_parser')"
            " or m.split('.')[0].endswith(('_msgs', '_interfaces', '_srvs')))\n"
            'print(bad)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, cwd=REPO).stdout.strip()
    assert out == '[]', out


@pytest.mark.parametrize('path', NODES, ids=lambda p: p.stem)
def test_no_node_imports_another_node(path):
    others = {p.stem for p in NODES} - {path.stem}
    imported = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            parts = (node.module or '').split('.')
            if node.level == 1 or 'nodes' in parts:
                imported.update(parts[-1:] + [a.name for a in node.names])
    assert not imported & others, imported & others
