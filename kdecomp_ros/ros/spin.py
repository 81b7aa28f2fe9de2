"""The common `main()` of the nodes: init, build, spin, shut down, exit status."""

from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.logging import get_logger

from .params import ParameterError

__all__ = ['run_node']


def run_node(make_node: Callable[[], object], name: str, args=None,
             threads: int = 0) -> int:
    """
    Run a node until shutdown; 0 on a clean stop, 1 when it could not start.

    Startup errors the node raises as ValueError (bad parameters, unloadable model file,
    unreadable bag, ...) are logged as one line and end the process with status 1.
    `threads` > 0 spins a MultiThreadedExecutor with that many threads.
    """
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
    except (ParameterError, ValueError, OSError) as exc:
        get_logger(name).error(f'cannot start: {exc}')
        rclpy.try_shutdown()
        return 1
    try:
        if threads > 0:
            executor = MultiThreadedExecutor(num_threads=threads)
            executor.add_node(node)
            executor.spin()
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
