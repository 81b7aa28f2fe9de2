"""
Spin an executor of a benchmark process until SIGINT or SIGTERM, for either executor.

rclpy's own signal handler shuts the context down, which calls EventsExecutor.wake(): in
rclpy 7.1.6 that hangs when it runs on the thread inside spin() (the process never
exits).  So the benchmark processes install no rclpy handler: a signal sets a flag and
the loop spins with a short timeout until it is set.
"""

import signal
import threading

__all__ = ['spin_until_signal']


def spin_until_signal(executor, period: float = 0.1) -> None:
    """Call executor.spin_once(period) until SIGINT or SIGTERM arrives."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    while not stop.is_set():
        executor.spin_once(timeout_sec=period)
