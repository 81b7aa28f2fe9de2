"""
Helpers for tests that run ROS 2 nodes as separate OS processes on a real DDS graph.

* `allocate_domain_id()`: a ROS_DOMAIN_ID no other test run on this machine holds (a lock
  file per id, held until the process exits), so parallel runs cannot cross-talk.
* `start_node(...)` / `stop(...)`: start a node (a module run with `python -m`, or an
  executable path) with parameters and remappings, its output captured to a log file; stop
  it with SIGINT, then SIGKILL after a timeout.  `NodeGroup` stops everything it started,
  and prints the logs of nodes when asked (e.g. on a test failure).
* `GraphClient` (kdecomp_ros.demo.client, re-exported): an rclpy node of the test itself,
  spun in a background thread, with helpers to call services and to set parameters on
  remote nodes with timeouts, and to wait for a DiagnosticStatus by name that satisfies a
  predicate.  `status_values` gives a status's values as a dict.
"""

from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional, Sequence

from kdecomp_ros.demo.client import GraphClient, status_text  # noqa: F401 - re-exported
from kdecomp_ros.demo.processes import allocate_domain_id  # noqa: F401 - re-exported
from kdecomp_ros.ros.diagnostics import values_of as status_values  # noqa: F401 - re-exported

REPO = Path(__file__).resolve().parents[1]
PYTHON = sys.executable


def ros_env(domain_id: int) -> Dict[str, str]:
    """Return a node process environment: its domain, loopback discovery, no buffering."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1', RCUTILS_COLORIZED_OUTPUT='0')
    return env


def _param_text(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_param_text(v) for v in value) + ']'
    if isinstance(value, str):
        return value if value else "''"
    return repr(value)


@dataclass
class NodeProcess:
    """A started node process and where its output goes."""

    name: str
    cmd: List[str]
    proc: subprocess.Popen
    log_path: Path

    def alive(self) -> bool:
        """Tell whether the process is still running."""
        return self.proc.poll() is None

    def log(self) -> str:
        """Return everything the node wrote so far."""
        try:
            return self.log_path.read_text(errors='replace')
        except OSError:
            return ''


def node_command(executable: str, params: Optional[dict] = None, name: Optional[str] = None,
                 remap: Optional[dict] = None, extra_args: Sequence[str] = (),
                 ros_args: Sequence[str] = ()) -> List[str]:
    """
    Return the command line of a node: a module path runs with `python -m`, else an executable.

    `extra_args` go before `--ros-args`, `ros_args` (e.g. --params-file F) right after it.
    """
    base = [PYTHON, '-m', executable] if '/' not in executable else [executable]
    args = ['--ros-args', *ros_args]
    for key, value in (params or {}).items():
        args += ['-p', f'{key}:={_param_text(value)}']
    if name:
        args += ['-r', f'__node:={name}']
    for source, target in (remap or {}).items():
        args += ['-r', f'{source}:={target}']
    return base + list(extra_args) + args


def start_node(executable: str, params: Optional[dict], domain_id: int,
               name: Optional[str] = None, remap: Optional[dict] = None,
               log_dir: Optional[Path] = None, extra_args: Sequence[str] = (),
               ros_args: Sequence[str] = (), env: Optional[dict] = None) -> NodeProcess:
    """Start a node process in `domain_id`, output to <log_dir>/<name>.log."""
    label = name or executable.rsplit('.', 1)[-1].rsplit('/', 1)[-1]
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix='kdecomp_ros_logs_'))
    log_path = log_dir / f'{label}-{time.monotonic_ns()}.log'
    cmd = node_command(executable, params, name, remap, extra_args, ros_args)
    full_env = ros_env(domain_id)
    full_env.update(env or {})
    with open(log_path, 'w') as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=full_env,
                                cwd=str(REPO), start_new_session=True)
    return NodeProcess(label, cmd, proc, log_path)


def stop(handle: NodeProcess, timeout: float = 10.0) -> int:
    """SIGINT, then SIGKILL (whole process group) after `timeout` s; the exit status."""
    if handle.alive():
        handle.proc.send_signal(signal.SIGINT)
        try:
            handle.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(handle.proc.pid, signal.SIGKILL)
            handle.proc.wait(timeout)
    return handle.proc.returncode


@dataclass
class NodeGroup:
    """Nodes started by one test (or fixture), all stopped together."""

    domain_id: int
    log_dir: Path
    nodes: List[NodeProcess] = field(default_factory=list)

    def start(self, executable: str, params: Optional[dict] = None, **kwargs) -> NodeProcess:
        """Start a node in this group's domain."""
        handle = start_node(executable, params, self.domain_id, log_dir=self.log_dir, **kwargs)
        self.nodes.append(handle)
        return handle

    def stop_all(self) -> Dict[str, int]:
        """Stop every node (newest first); their exit statuses by name."""
        return {h.name: stop(h) for h in reversed(self.nodes)}

    def logs(self) -> str:
        """Return all logs, one section per node."""
        return '\n'.join(f'===== {h.name}: {" ".join(h.cmd)}\n{h.log()}' for h in self.nodes)
