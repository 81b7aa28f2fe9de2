"""
A service answered when a long job is done, served beside a node spun by EventsExecutor.

The learner's `~/start_offline_phase` answers when the offline phase has finished: its
callback is a coroutine that awaits a worker thread while the node goes on taking the
samples the worker waits for.  rclpy 7.1.6's EventsExecutor cannot run a coroutine service
callback (it hands the coroutine to `send_response`, which raises TypeError: docs/RATES.md,
"Executors and draining"), and a plain callback that waited would hold the node's only
thread.  So the service lives on a side node of the same context, in the node's namespace
and under the name the node resolves (its remappings applied), spun by a
SingleThreadedExecutor in a thread of its own.  The side node takes no global arguments
(a `__node` remapping meant for the node would give it the node's name) and serves no
parameters.  The callback runs on that thread: what it shares with the node's callbacks
must be guarded by the caller (the learner holds one lock around every session call).
"""

import threading
from typing import Callable

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

__all__ = ['AwaitedService']

_POLL = 0.1             # s: how often the side thread looks at its stop flag


class AwaitedService:
    """One service of `node`, whose (coroutine) callback runs on a thread of its own."""

    def __init__(self, node: Node, srv_type, name: str, callback: Callable):
        self._node = Node(f'{node.get_name()}_{name.rsplit("/", 1)[-1]}',
                          namespace=node.get_namespace(), context=node.context,
                          use_global_arguments=False, start_parameter_services=False)
        # Reentrant: a second call while the first awaits is answered (refused) at once.
        self._node.create_service(srv_type, node.resolve_service_name(name), callback,
                                  callback_group=ReentrantCallbackGroup())
        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(self._node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=f'service {name}',
                                        daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while not self._stop.is_set():
                self._executor.spin_once(timeout_sec=_POLL)
        except ExternalShutdownException:
            pass                        # the context went down first: nothing to serve

    def destroy(self) -> None:
        """Stop the side thread, then destroy its node (before the context shuts down)."""
        self._stop.set()
        self._thread.join()
        self._executor.shutdown(timeout_sec=0.0)
        self._node.destroy_node()
