"""
Start and stop the graph's nodes as separate OS processes, leaving no orphans.

The one process helper of the demo, the tests, the soak run and the benchmarks.  Each node
runs as `python -m kdecomp_ros.nodes.<node>` (or another module, or an installed executable)
in its own session with a private ROS_DOMAIN_ID, its parameters in a generated
`--params-file`, and its output in a log file.  Stopping sends SIGINT (the nodes finalise,
e.g. the recorder closes its bag), then SIGKILL to the session after a grace period.
"""

import fcntl
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional, Sequence

import yaml

__all__ = ['allocate_domain_id', 'NodeCrashed', 'NodeProcess', 'ProcessGroup', 'ros_environment']


class NodeCrashed(RuntimeError):
    """A node process exited while it was still needed."""


_LOCK_DIR = Path(tempfile.gettempdir()) / 'kdecomp_ros_domain_ids'
_held_locks = []


def allocate_domain_id(first: int = 100, last: int = 199) -> int:
    """
    Return a ROS_DOMAIN_ID that no other kdecomp_ros process on this machine holds.

    A lock file per id, held until this process exits, so that two demos (or a demo and a
    test run) never share a domain: a learner that hears two arms learns garbage.
    """
    _LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() % (last - first + 1)
    for k in range(last - first + 1):
        domain = first + (start + k) % (last - first + 1)
        f = open(_LOCK_DIR / f'{domain}.lock', 'w')
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _held_locks.append(f)
        return domain
    raise RuntimeError(f'no free ROS_DOMAIN_ID in [{first}, {last}]')


def ros_environment(domain_id: int) -> Dict[str, str]:
    """Return the environment for nodes on a private domain, discovery on this machine."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'       # plain text logs
    return env


class NodeProcess:
    """One running node, its command line and where its log goes."""

    def __init__(self, name: str, cmd: List[str], popen: subprocess.Popen, log_path: Path):
        self.name = name
        self.cmd = cmd
        self.popen = popen
        self.log_path = log_path

    def alive(self) -> bool:
        """Tell whether the process is still running."""
        return self.popen.poll() is None

    def log(self) -> str:
        """Return everything the node wrote so far."""
        try:
            return self.log_path.read_text(errors='replace')
        except OSError:
            return ''

    def log_tail(self, lines: int = 15) -> str:
        """Return the last lines of the node's log."""
        return '\n'.join(self.log().splitlines()[-lines:])

    def stop(self, grace: float = 10.0) -> Optional[int]:
        """SIGINT, wait up to `grace` seconds, then SIGKILL; return the exit status."""
        if self.alive():
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(grace)
            except subprocess.TimeoutExpired:
                self.kill_hung()
        return self.popen.returncode

    def dump_stacks(self) -> None:
        """Have a running node write every thread's stack to its log (to see where it hangs)."""
        if self.alive():
            # The nodes' faulthandler signal (ros/spin.py DUMP_SIGNAL; rclpy-free here).
            self.popen.send_signal(signal.SIGUSR1)
            time.sleep(1.0)

    def kill_hung(self) -> None:
        """SIGKILL a node that did not stop, after it dumped its threads' stacks to its log."""
        self.dump_stacks()
        self.kill()

    def kill(self) -> None:
        """SIGKILL the node's session now (fault injection, or a node that will not stop)."""
        if self.alive():
            try:
                os.killpg(self.popen.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass                # exited between the check and the signal
            self.popen.wait()


class ProcessGroup:
    """The nodes of one run (or one test); a context manager that always stops them all."""

    def __init__(self, domain_id: int, log_dir: Path):
        self.domain_id = domain_id
        self.env = ros_environment(domain_id)
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.nodes: List[NodeProcess] = []

    def start(self, node: str, params: Optional[dict] = None, name: Optional[str] = None,
              module: Optional[str] = None, namespace: Optional[str] = None,
              executable: Optional[str] = None, remap: Optional[Dict[str, str]] = None,
              ros_args: Sequence[str] = (), env: Optional[Dict[str, str]] = None,
              args: Sequence[str] = ()) -> NodeProcess:
        """
        Start `kdecomp_ros.nodes.<node>` (or `module`, or the program `executable`).

        `args` are the program's own arguments, before `--ros-args` (e.g. the script and the
        options of a benchmark process run by `executable` sys.executable); `remap` maps
        topic names to others; `ros_args` go right after `--ros-args` (e.g. a
        `--params-file` of defaults, which `params` then override); `env` adds variables.
        """
        name = name or node
        label = self._label(f'{namespace.strip("/").replace("/", "_")}_{name}'
                            if namespace else name)
        program = [executable] if executable else [
            sys.executable, '-m', module or f'kdecomp_ros.nodes.{node}']
        cmd = program + list(args) + ['--ros-args', *ros_args, '-r', f'__node:={name}']
        if namespace:
            cmd += ['-r', f'__ns:={namespace}']
        for source, target in (remap or {}).items():
            cmd += ['-r', f'{source}:={target}']
        if params:
            params_file = self.log_dir / f'{label}.params.yaml'
            # '/**' matches the node whatever its name and namespace.
            params_file.write_text(yaml.safe_dump({'/**': {'ros__parameters': params}}))
            cmd += ['--params-file', str(params_file)]
        log_path = self.log_dir / f'{label}.log'
        with open(log_path, 'wb') as log:
            popen = subprocess.Popen(cmd, env={**self.env, **(env or {})}, stdout=log,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True)
        process = NodeProcess(label, cmd, popen, log_path)
        self.nodes.append(process)
        return process

    def _label(self, base: str) -> str:
        """Return `base`, or `base-2`, ... for a node restarted in this group (its own log)."""
        taken = {p.log_path.stem for p in self.nodes}
        label, k = base, 1
        while label in taken:
            k += 1
            label = f'{base}-{k}'
        return label

    def check(self) -> None:
        """Raise NodeCrashed if any node has exited."""
        for node in self.nodes:
            if not node.alive():
                raise NodeCrashed(f'{node.name} exited with status {node.popen.returncode}; '
                                  f'last log lines:\n{node.log_tail()}')

    def stop_all(self, grace: float = 10.0) -> Dict[str, Optional[int]]:
        """Stop every node, recorders last so that they catch the others' final messages."""
        others = [n for n in self.nodes if not n.name.startswith('recorder')]
        recorders = [n for n in self.nodes if n.name.startswith('recorder')]
        for batch in (others, recorders):
            for node in batch:
                if node.alive():
                    node.popen.send_signal(signal.SIGINT)
            deadline = time.monotonic() + grace
            for node in batch:
                try:
                    node.popen.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    node.kill_hung()
        return {node.name: node.popen.returncode for node in self.nodes}

    def logs(self) -> str:
        """Return all logs, one section per node with its command line."""
        return '\n'.join(f'===== {n.name}: {" ".join(n.cmd)}\n{n.log()}' for n in self.nodes)

    def __enter__(self) -> 'ProcessGroup':
        return self

    def __exit__(self, *exc) -> None:
        self.stop_all()
