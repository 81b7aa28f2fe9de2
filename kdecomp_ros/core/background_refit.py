"""
Concurrent refits on a worker thread, so that a live learner never waits for one.

The learner node answers joint states on the thread that learns, and a joint refit of the
replay memory (core.online, tens of ms for paper5 PSOM) held every answer behind it.  Here
the refit runs on a copy of the model in one worker thread (numpy's BLAS products and
solves release the GIL) while learning goes on.  When it is done, its correction (the
copy's weights after the refit minus before) is added to the weights as they are by then:
the replayed steps made meanwhile are kept, and the correction is the same one the refit
would have made in place, a few samples later.  A correction for a model that was reset or
shifted meanwhile (another `generation`) is dropped.
"""

from concurrent.futures import Future, ThreadPoolExecutor
import copy
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np

from .decomposition import Decomposition

__all__ = ['BackgroundRefit']


class BackgroundRefit:
    """At most one refit in flight on a worker thread; its corrections, once done."""

    def __init__(self):
        self._executor: Optional[ThreadPoolExecutor] = None
        self._job: Optional[Future] = None
        self._generation = None

    def busy(self) -> bool:
        """Return whether a refit is in flight (finished ones count until taken)."""
        return self._job is not None

    def submit(self, decomp: Decomposition, chains: Sequence[int],
               refit: Callable[[Decomposition], None], generation: int) -> None:
        """Run `refit` on a copy of `decomp` in the worker; the chains' corrections follow."""
        if self._job is not None:
            raise RuntimeError('a refit is already in flight')
        if self._executor is None:
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix='refit')
        model = copy.deepcopy(decomp)
        before = [model.chains[j].weights.copy() for j in chains]

        def run() -> List[Tuple[int, np.ndarray]]:
            refit(model)
            return [(j, model.chains[j].weights - b) for j, b in zip(chains, before)]
        self._job = self._executor.submit(run)
        self._generation = generation

    def take(self, generation: int,
             wait: bool = False) -> Optional[List[Tuple[int, np.ndarray]]]:
        """
        Return the finished refit's (chain, correction) pairs, or None (none, not done, stale).

        `wait` blocks until the refit in flight is done.  An exception in the refit is
        raised here, in the learner's thread.
        """
        if self._job is None or not (wait or self._job.done()):
            return None
        job, self._job = self._job, None
        corrections = job.result()
        return corrections if self._generation == generation else None
