"""
The common `main()` of the nodes: init, build, spin, shut down, exit status.

Nodes are spun by rclpy's EventsExecutor (the `executor` parameter; `single` selects the
SingleThreadedExecutor): it takes and dispatches a message for ~20 us where the
SingleThreadedExecutor, which rebuilds its wait set on every spin, takes ~110 us, and at
a driver's 1 kHz that is a tenth of a core per node (docs/RATES.md).  Either runs one
callback at a time; rclpy's MultiThreadedExecutor costs ~10x the CPU per message.  A
callback that must wait for a job (the learner's offline phase) is served beside the node
(ros/awaited_service.py): EventsExecutor 7.1.6 cannot run coroutine service callbacks.

SIGINT and SIGTERM stop the node cleanly (exit status 0).  rclpy's own signal handlers are
not installed: they shut the context down from the signal handler while the executor may be
inside `take_message`, which then fails with `RuntimeError: Unable to convert call argument`
(a race that made nodes exit 1 with a traceback on SIGINT), and under EventsExecutor the
context's shutdown calls its `wake()`, which hangs on the thread inside `spin_once`.  Here a
stop signal sets a flag (Python runs its handler on the main thread); the main thread spins
with a short timeout until the flag is set, so it stops within `_POLL` s even when nothing
arrives (EventsExecutor 7.1.6 supports no guard condition to wake it), then shuts the
executor down (running callbacks get up to `_DRAIN` s) and destroys the node and the
context, in that order.  Only the main thread touches the executor.
(`spin_until_future_complete` is not used: it adds a done-callback to the future on every
callback it runs, which grows without bound in a long-running node.)

Once a node is built, the objects alive then (the modules of NumPy, SciPy and rclpy, the
node, a learner's model) are moved out of the garbage collector's generations
(`freeze_heap`): a full collection scanned them all, 35 ms on the learner, every few
seconds of a 1 kHz stream (~35 joint states unanswered each time).

NumPy's BLAS runs on one thread in a node: its work is many small products (a 1 x 125
basis against 125 x 12 weights per joint state, a 125 x 125 solve per online refit), where
OpenBLAS's worker threads only add hand-offs and spin-waits on cores the driver and the
other nodes need (a 125 x 125 solve measured 1.5-78 ms with two threads on the loaded
2-core machine, 0.23 ms with one).
"""

import faulthandler
import gc
import signal
import threading
from typing import Callable, Optional, Tuple, Type, Union

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.logging import get_logger
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from threadpoolctl import threadpool_limits

from .params import as_str, ParamSpec
from ..errors import UserInputError

__all__ = ['DUMP_SIGNAL', 'EXECUTOR_SPEC', 'freeze_heap', 'run_in_thread', 'run_node',
           'STOP_SIGNALS']

STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}
# A node that does not stop is sent this before SIGKILL: it dumps every thread's stack to its
# log (graph/processes.py), so that a hang at shutdown says where it hangs.
DUMP_SIGNAL = signal.SIGUSR1
_DRAIN = 2.0            # s: how long running callbacks may take to finish at a stop
_POLL = 0.1             # s: how often the spinning thread looks at the stop flag
_EXECUTORS = {'events': EventsExecutor, 'single': SingleThreadedExecutor}
EXECUTOR_SPEC = ParamSpec('executor', 'events', 'Executor that spins the node: events '
                          '(rclpy.experimental.EventsExecutor, ~20 us per message) or single '
                          '(SingleThreadedExecutor, ~110 us per message).',
                          as_str(tuple(_EXECUTORS)))


def freeze_heap() -> None:
    """
    Move every object alive now out of the collector's generations (gc.freeze).

    A full collection then scans only what was allocated since.  Called once a node is
    built, and by the learner once its session (the model) is: what lives as long as the
    node need not be scanned again and again.
    """
    gc.freeze()


def run_in_thread(function: Callable[[], object],
                  errors: Union[Type[Exception], Tuple[Type[Exception], ...]]) -> Future:
    """
    Run function() in a daemon thread; return the Future of its result.

    An exception of type `errors` becomes the Future's exception (awaiting it raises it);
    any other propagates in the thread with its traceback.  A coroutine callback awaits the
    Future, so the executor goes on spinning meanwhile (the learner's offline phase).
    """
    future = Future()

    def run() -> None:
        try:
            future.set_result(function())
        except errors as exc:
            future.set_exception(exc)

    threading.Thread(target=run, daemon=True).start()
    return future


def run_node(make_node: Callable[[], object], name: str, args=None,
             finalise: Optional[Callable[[object], None]] = None) -> int:
    """
    Run a node until SIGINT/SIGTERM; 0 on a clean stop, 1 when it could not start.

    A UserInputError while building the node (a bad parameter, an unloadable model file, an
    unreadable bag, ...: kdecomp_ros/errors.py), or raised by a callback (a robot
    description that arrives unusable), is logged as one line and ends the process with
    status 1.  Any other exception propagates with its traceback (exit status 1 too):
    it is a bug, and a one-line "cannot start" would hide where.  The node declares
    `EXECUTOR_SPEC` (the executor that spins it).  `finalise(node)` runs after spinning
    stopped, before the node is destroyed (the recorder closes its bag there).
    """
    faulthandler.register(DUMP_SIGNAL, all_threads=True)
    threadpool_limits(1, user_api='blas')
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in STOP_SIGNALS}

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        try:
            node = make_node()
        except UserInputError as exc:
            get_logger(name).error(f'cannot start: {exc}')
            return 1
        executor = _EXECUTORS[node.get_parameter(EXECUTOR_SPEC.name).value]()
        executor.add_node(node)
        freeze_heap()
        try:
            while not stop.is_set():
                executor.spin_once(timeout_sec=_POLL)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except UserInputError as exc:
            # What a node waits for before it can work (its robot description) can be bad.
            get_logger(name).error(f'cannot start: {exc}')
            return 1
        finally:
            executor.shutdown(timeout_sec=_DRAIN)
            if finalise is not None:
                finalise(node)
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
