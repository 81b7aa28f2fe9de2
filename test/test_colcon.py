"""
colcon build of the package in a temporary directory; each installed executable starts.

Runs `colcon build --base-paths <repo> --build-base <tmp>/build --install-base <tmp>/install`
(colcon-core + colcon-ros from requirements-dev.txt), checks the executables and the ament
index marker, then starts each executable with `--ros-args -p ...`, waits until its node is
on the graph and stops it with SIGINT (exit status 0).
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys

from kdecomp_ros.graph.client import GraphClient
from kdecomp_ros.graph.processes import allocate_domain_id, ProcessGroup
import pytest

REPO = Path(__file__).resolve().parents[1]
EXECUTABLES = ('sim_arm', 'learner', 'evaluator')


@pytest.fixture(scope='module')
def install(tmp_path_factory):
    """Return the install base of a fresh colcon build."""
    colcon = shutil.which('colcon', path=str(Path(sys.executable).parent)) or 'colcon'
    tmp = tmp_path_factory.mktemp('colcon')
    env = dict(os.environ, PATH=f'{Path(sys.executable).parent}:{os.environ["PATH"]}')
    result = subprocess.run(
        [colcon, '--log-base', str(tmp / 'log'), 'build', '--base-paths', str(REPO),
         '--build-base', str(tmp / 'build'), '--install-base', str(tmp / 'install')],
        cwd=tmp, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    return tmp / 'install'


def test_colcon_installs_executables_and_index(install):
    lib = install / 'kdecomp_ros' / 'lib' / 'kdecomp_ros'
    for exe in EXECUTABLES:
        assert os.access(lib / exe, os.X_OK), sorted(p.name for p in lib.iterdir())
    marker = install / 'kdecomp_ros' / 'share' / 'ament_index' / 'resource_index' / 'packages'
    assert (marker / 'kdecomp_ros').is_file()
    config = install / 'kdecomp_ros' / 'share' / 'kdecomp_ros' / 'config'
    assert (config / 'learner.yaml').is_file()
    # Robot presets of both kinds: DH YAMLs and URDFs.
    assert (config / 'robots' / 'ur5.yaml').is_file()
    assert (config / 'robots' / 'ur5_urdf.urdf').is_file()


def test_installed_executables_start(install, tmp_path):
    lib = install / 'kdecomp_ros' / 'lib' / 'kdecomp_ros'
    site = next((install / 'kdecomp_ros' / 'lib').glob('python3*/site-packages'))
    group = ProcessGroup(allocate_domain_id(), tmp_path)
    env = {'PYTHONPATH': f'{site}:{os.environ.get("PYTHONPATH", "")}'}
    params = {'sim_arm': {'joint_state_rate_hz': 20.0}, 'learner': {'mode': 'frozen'},
              'evaluator': {'period': 0.5, 'test_size': 10}}
    client = GraphClient(group.domain_id)
    try:
        config = install / 'kdecomp_ros' / 'share' / 'kdecomp_ros' / 'config'
        for exe in EXECUTABLES:
            group.start(exe, params[exe], executable=str(lib / exe), env=env,
                        ros_args=['--params-file', str(config / f'{exe}.yaml')])
        for exe in EXECUTABLES:
            client.wait_for_node(f'/{exe}', timeout=30)
    finally:
        client.close()
        statuses = group.stop_all()
        print(group.logs())
    assert statuses == dict.fromkeys(EXECUTABLES, 0)
    for handle in group.nodes:   # the installed copy ran, not the source tree
        assert str(install) in handle.cmd[0]
