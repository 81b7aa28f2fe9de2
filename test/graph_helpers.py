"""
Helpers for tests that run ROS 2 nodes as separate OS processes on a real DDS graph.

* `allocate_domain_id()`: a ROS_DOMAIN_ID no other test run on this machine holds (a lock
  file per id, held until the process exits), so parallel runs cannot cross-talk.
* `start_node(...)` / `stop(...)`: start a node (a module run with `python -m`, or an
  executable path) with parameters and remappings, its output captured to a log file; stop
  it with SIGINT, then SIGKILL after a timeout.  `NodeGroup` stops everything it started,
  and prints the logs of nodes when asked (e.g. on a test failure).
* `GraphClient`: an rclpy node of the test itself, spun in a background thread, with
  helpers to call services and to set parameters on remote nodes with timeouts, to wait
  for a DiagnosticStatus by name that satisfies a predicate, and to subscribe/publish.
"""

from dataclasses import dataclass, field
import fcntl
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Callable, Dict, List, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import QoSProfile, ReliabilityPolicy

REPO = Path(__file__).resolve().parents[1]
PYTHON = sys.executable
_LOCK_DIR = Path(tempfile.gettempdir()) / 'kdecomp_ros_domain_ids'
_held_locks = []


def allocate_domain_id(first: int = 100, last: int = 199) -> int:
    """Return a ROS_DOMAIN_ID held exclusively by this process (until it exits)."""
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


def _wait_future(future, timeout: float, what: str):
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    if not done.wait(timeout):
        future.cancel()
        raise TimeoutError(f'{what}: no answer within {timeout:g} s')
    return future.result()


class GraphClient:
    """The test's own node, in its own context and domain, spun in a background thread."""

    def __init__(self, domain_id: int, name: str = 'test_client'):
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._lock = threading.Condition()
        self._statuses: Dict[str, list] = {}        # name -> [(receive time, status)]
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      QoSProfile(depth=100,
                                                 reliability=ReliabilityPolicy.RELIABLE))
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:   # noqa: B902 - the context is shut down at close()
            pass

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        now = time.monotonic()
        with self._lock:
            for status in msg.status:
                history = self._statuses.setdefault(status.name, [])
                history.append((now, status))
                del history[:-50]
            self._lock.notify_all()

    def close(self) -> None:
        """Shut the client down."""
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(5.0)

    def call(self, srv_type, name: str, request=None, timeout: float = 10.0,
             service_timeout: float = 20.0):
        """Call a service; TimeoutError when it does not appear or answer in time."""
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=service_timeout):
                raise TimeoutError(f'service {name} did not appear within {service_timeout} s')
            future = client.call_async(request if request is not None else srv_type.Request())
            return _wait_future(future, timeout, f'service {name}')
        finally:
            self.node.destroy_client(client)

    def call_async(self, srv_type, name: str, request=None, service_timeout: float = 20.0):
        """Start a service call; returns the future (wait with `wait_future`)."""
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=service_timeout):
            raise TimeoutError(f'service {name} did not appear within {service_timeout} s')
        return client.call_async(request if request is not None else srv_type.Request())

    @staticmethod
    def wait_future(future, timeout: float, what: str = 'call'):
        """Wait for a future from `call_async`."""
        return _wait_future(future, timeout, what)

    def set_parameters(self, node_name: str, values: dict, timeout: float = 10.0) -> list:
        """Set parameters of a remote node; its SetParametersResult list."""
        request = SetParameters.Request(parameters=[
            Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        return self.call(SetParameters, f'{node_name}/set_parameters', request,
                         timeout).results

    def get_parameters(self, node_name: str, names: Sequence[str], timeout: float = 10.0):
        """Return the values of remote parameters, as Python values."""
        response = self.call(GetParameters, f'{node_name}/get_parameters',
                             GetParameters.Request(names=list(names)), timeout)
        return [parameter_value_to_python(v) for v in response.values]

    def wait_for_status(self, name: str, predicate: Callable = lambda s: True,
                        timeout: float = 30.0, since: Optional[float] = None):
        """
        Return the first status `name` received after `since` (default: now) that satisfies it.

        TimeoutError names the last status seen, to make failures readable.
        """
        since = time.monotonic() if since is None else since
        deadline = time.monotonic() + timeout
        with self._lock:
            while True:
                for received, status in self._statuses.get(name, []):
                    if received >= since and predicate(status):
                        return status
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    history = self._statuses.get(name, [])
                    last = history[-1][1] if history else None
                    raise TimeoutError(f'no status {name!r} as wanted within {timeout:g} s; '
                                       f'last: {status_text(last)}')
                self._lock.wait(min(remaining, 0.5))

    def node_names(self) -> List[str]:
        """Return the fully qualified names of the nodes on the graph."""
        return [f'{ns.rstrip("/")}/{n}' for n, ns in self.node.get_node_names_and_namespaces()]

    def wait_for_node(self, name: str, timeout: float = 20.0) -> None:
        """Wait until a node named `name` (fully qualified, e.g. /sim_arm) is on the graph."""
        deadline = time.monotonic() + timeout
        while name not in self.node_names():
            if time.monotonic() > deadline:
                raise TimeoutError(f'node {name} not seen within {timeout} s: '
                                   f'{self.node_names()}')
            time.sleep(0.2)


def status_values(status) -> Dict[str, str]:
    """Return the KeyValue list of a DiagnosticStatus as a dict."""
    return {kv.key: kv.value for kv in status.values}


def status_text(status) -> str:
    """Render a DiagnosticStatus (or None) on one line."""
    if status is None:
        return 'none'
    return f'level {status.level!r} {status.message!r} {status_values(status)}'
