"""
A client node that drives a running graph: services, remote parameters, diagnostics.

It has its own rclpy context and domain and spins in a background thread, so that the
caller (the demo scenario, a benchmark, a test) can block on answers with timeouts while
subscriptions keep flowing.  The tests, the soak run and the benchmarks use it too.
"""

import os
import threading
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from ..ros.diagnostics import values_of
from ..ros.qos import COMMAND

__all__ = ['GraphClient', 'status_text']

# Statuses kept per name, newest last (enough for `wait_for_status(since=...)`).
_HISTORY = 50


def status_text(status: Optional[DiagnosticStatus]) -> str:
    """Render a DiagnosticStatus (or None) on one line."""
    if status is None:
        return 'none'
    return f'level {status.level!r} {status.message!r} {values_of(status)}'


def _wait_future(future, timeout: float, what: str):
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    if not done.wait(timeout):
        future.cancel()
        raise TimeoutError(f'{what}: no answer within {timeout:g} s')
    return future.result()


class GraphClient:
    """An rclpy context of its own, one node, and an executor thread."""

    def __init__(self, domain_id: int, name: str = 'kdecomp_client'):
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._lock = threading.Condition()
        self._statuses: Dict[str, List[Tuple[float, DiagnosticStatus]]] = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      QoSProfile(depth=100,
                                                 reliability=ReliabilityPolicy.RELIABLE))
        self._command = None
        self._clients: Dict[Tuple[type, str], object] = {}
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
                del history[:-_HISTORY]
            self._lock.notify_all()

    def close(self) -> None:
        """Stop the executor thread, then destroy the node and shut the context down."""
        self.executor.shutdown(timeout_sec=2.0)
        # The spinning thread must be out of the executor before its node goes away.
        self._thread.join(5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    # -- services and parameters ---------------------------------------------------------

    def _client(self, srv_type, name: str, service_timeout: float):
        """Return this node's client of a service, made once: see `call` for why."""
        client = self._clients.get((srv_type, name))
        if client is None:
            client = self._clients[(srv_type, name)] = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=service_timeout):
            raise TimeoutError(f'service {name} did not appear within {service_timeout} s')
        return client

    def call(self, srv_type, name: str, request=None, timeout: float = 10.0,
             service_timeout: float = 20.0, attempts: int = 1):
        """
        Call a service; TimeoutError when it does not appear or answer in time.

        A client that has just appeared can lose its first answer: the server drops a
        response whose reader it has not discovered yet (ros2/rmw_fastrtps#842, more often
        on a loaded machine).  Clients are therefore kept, so discovery happens once, and
        an idempotent call (parameters) may be sent again, `attempts` times in all.
        """
        client = self._client(srv_type, name, service_timeout)
        request = request if request is not None else srv_type.Request()
        for attempt in range(1, attempts + 1):
            try:
                return _wait_future(client.call_async(request), timeout, f'service {name}')
            except TimeoutError:
                if attempt == attempts:
                    raise

    def call_async(self, srv_type, name: str, request=None, service_timeout: float = 20.0):
        """Start a service call; returns the future (wait with `wait_future`)."""
        client = self._client(srv_type, name, service_timeout)
        return client.call_async(request if request is not None else srv_type.Request())

    @staticmethod
    def wait_future(future, timeout: float, what: str = 'call'):
        """Wait for a future from `call_async`."""
        return _wait_future(future, timeout, what)

    def trigger(self, name: str, timeout: float,
                service_timeout: float = 20.0) -> Tuple[bool, str]:
        """Call a std_srvs/Trigger service; return (success, message)."""
        answer = self.call(Trigger, name, timeout=timeout, service_timeout=service_timeout)
        return answer.success, answer.message

    def set_parameters(self, node_name: str, values: dict,
                       timeout: float = 10.0) -> List[SetParametersResult]:
        """Set parameters of a remote node; its SetParametersResult list."""
        request = SetParameters.Request(parameters=[
            Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        return self.call(SetParameters, f'{node_name}/set_parameters', request,
                         timeout, attempts=2).results

    def get_parameters(self, node_name: str, names: Sequence[str], timeout: float = 10.0):
        """Return the values of remote parameters, as Python values."""
        response = self.call(GetParameters, f'{node_name}/get_parameters',
                             GetParameters.Request(names=list(names)), timeout, attempts=2)
        return [parameter_value_to_python(v) for v in response.values]

    # -- diagnostics and the graph -------------------------------------------------------

    def latest(self, name: str) -> Optional[DiagnosticStatus]:
        """Return the newest status called `name`, or None."""
        newest = self.latest_received(name)
        return newest[1] if newest else None

    def latest_received(self, name: str) -> Optional[Tuple[float, DiagnosticStatus]]:
        """Return (time.monotonic() at its reception, the newest status `name`), or None."""
        with self._lock:
            history = self._statuses.get(name)
            return history[-1] if history else None

    def latest_with_key(self, key: str) -> Optional[DiagnosticStatus]:
        """Return the newest status that carries `key` (e.g. the learner's samples_learned)."""
        with self._lock:
            found = [h[-1] for h in self._statuses.values()
                     if h and any(kv.key == key for kv in h[-1][1].values)]
        return max(found, key=lambda item: item[0])[1] if found else None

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

    def command(self, names, positions: np.ndarray) -> None:
        """Publish one joint target on `joint_command`: the robot's 'work' motion."""
        if self._command is None:
            self._command = self.node.create_publisher(JointState, 'joint_command', COMMAND)
        msg = JointState(name=list(names), position=[float(v) for v in positions])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self._command.publish(msg)
