"""
A client node that drives a running graph: services, remote parameters, diagnostics.

It spins in a background thread so that the caller (the demo scenario, a test) can block on
service answers with timeouts while subscriptions keep flowing.
"""

import threading
import time
from typing import Dict, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from ..ros.qos import COMMAND, DIAGNOSTICS

__all__ = ['GraphClient']


class GraphClient:
    """An rclpy context of its own, one node, and an executor thread."""

    def __init__(self, domain_id: int, name: str = 'kdecomp_demo'):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, context=self.context)
        self.statuses: Dict[str, Tuple[float, int, Dict[str, str]]] = {}
        self._lock = threading.Lock()
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      DIAGNOSTICS)
        self._command = self.node.create_publisher(JointState, 'joint_command', COMMAND)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._executor.spin, daemon=True)
        self._thread.start()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        now = time.monotonic()
        with self._lock:
            for status in msg.status:
                level = status.level[0] if isinstance(status.level, bytes) else status.level
                self.statuses[status.name] = (now, int(level),
                                              {kv.key: kv.value for kv in status.values})

    def status(self, name: str) -> Optional[Tuple[float, int, Dict[str, str]]]:
        """Return (receive time, level, values) of the newest status called `name`."""
        with self._lock:
            return self.statuses.get(name)

    def status_with_key(self, key: str) -> Optional[Tuple[float, int, Dict[str, str]]]:
        """Return the newest status that carries `key` (e.g. the learner's samples_learned)."""
        with self._lock:
            found = [s for s in self.statuses.values() if key in s[2]]
        return max(found, key=lambda s: s[0]) if found else None

    def _wait(self, future, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise TimeoutError(f'no answer from {what} within {timeout:.0f} s')
            time.sleep(0.01)
        return future.result()

    def wait_for_service(self, srv_type, name: str, timeout: float):
        """Return a client for service `name` once it is available."""
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f'service {name} did not appear within {timeout:.0f} s')
        return client

    def trigger(self, name: str, timeout: float) -> Tuple[bool, str]:
        """Call a std_srvs/Trigger service; return (success, message)."""
        client = self.wait_for_service(Trigger, name, timeout)
        answer = self._wait(client.call_async(Trigger.Request()), timeout, name)
        return answer.success, answer.message

    def set_parameters(self, node: str, values: dict, timeout: float = 10.0) -> None:
        """Set parameters on a remote node; raise if any is refused."""
        client = self.wait_for_service(SetParameters, f'{node}/set_parameters', timeout)
        request = SetParameters.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        answer = self._wait(client.call_async(request), timeout, f'{node}/set_parameters')
        refused = [f'{name}: {r.reason}' for name, r in zip(values, answer.results)
                   if not r.successful]
        if refused:
            raise RuntimeError(f'{node} refused ' + '; '.join(refused))

    def command(self, names, positions: np.ndarray) -> None:
        """Publish one joint target: the robot's 'work' motion."""
        msg = JointState(name=list(names), position=[float(v) for v in positions])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self._command.publish(msg)

    def close(self) -> None:
        """Stop the executor thread, then destroy the node and shut the context down."""
        self._executor.shutdown()
        # The spinning thread must be out of the executor before its node goes away.
        self._thread.join(timeout=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
