"""
Spin an executor of a benchmark process until SIGINT or SIGTERM, for either executor.

rclpy's own signal handler shuts the context down, which calls EventsExecutor.wake(): in
rclpy 7.1.6 that hangs when it runs on the thread inside spin() (the process never
exits).  So the benchmark processes install no rclpy handler: a signal sets a flag and
the loop spins with a short timeout until it is set.
"""

import signal
import threading

import rclpy
from rclpy.signals import SignalHandlerOptions

__all__ = ['run_until_signal', 'spin_until_signal']


def spin_until_signal(executor, period: float = 0.1) -> None:
    """Call executor.spin_once(period) until SIGINT or SIGTERM arrives."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    while not stop.is_set():
        executor.spin_once(timeout_sec=period)


def run_until_signal(make_node, make_executor, args) -> int:
    """Init rclpy without its signal handler, spin make_node() until a signal; exit 0."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = make_node()
    executor = make_executor()
    executor.add_node(node)
    try:
        spin_until_signal(executor)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
