"""
Concurrent refits done beside learning, so that a live learner never waits for one.

The learner node answers joint states on the thread that learns, and a joint refit of the
replay memory (core.online, ~40 ms for paper5 PSOM) held every answer behind it.  Here the
refit runs on a copy of the model while learning goes on: `SlicedRefit` runs one slice of
it (a few ms, core.joint_refit's steps) per learned sample, on the learner's thread;
`BackgroundRefit` runs it whole on a worker thread (numpy's BLAS products and solves
release the GIL).  When it is done, its correction (the copy's weights after the refit
minus before) is added to the weights as they are by then: the replayed steps made
meanwhile are kept, and the correction is the same one the refit would have made in
place, some samples later.  A correction for a model that was reset or shifted meanwhile
(another `generation`) is dropped.  The slices make the same corrections whatever the
timing; the worker's arrive when the machine lets it finish.
"""

from concurrent.futures import Future, ThreadPoolExecutor
import copy
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np

from .decomposition import Decomposition
from .joint_refit import advance, run_steps, Steps

__all__ = ['BackgroundRefit', 'SlicedRefit']

# A refit: its steps on a model (core.joint_refit), sliced or whole as the runner asks.
Refit = Callable[[Decomposition, bool], Steps]


def _corrections(model: Decomposition, chains: Sequence[int],
                 before: List[np.ndarray]) -> List[Tuple[int, np.ndarray]]:
    return [(j, model.chains[j].weights - b) for j, b in zip(chains, before)]


class SlicedRefit:
    """At most one refit in flight, on a copy of the model, a slice per call of `take`."""

    def __init__(self):
        self._steps: Optional[Steps] = None
        self._done = None
        self._generation = None

    def busy(self) -> bool:
        """Return whether a refit is in flight."""
        return self._steps is not None

    def submit(self, decomp: Decomposition, chains: Sequence[int], refit: Refit,
               generation: int) -> None:
        """Start `refit` on a copy of `decomp`; its slices run in the calls of `take`."""
        if self._steps is not None:
            raise RuntimeError('a refit is already in flight')
        model = copy.deepcopy(decomp)
        before = [model.chains[j].weights.copy() for j in chains]
        self._steps = refit(model, True)
        self._done = lambda: _corrections(model, chains, before)
        self._generation = generation

    def take(self, generation: int,
             wait: bool = False) -> Optional[List[Tuple[int, np.ndarray]]]:
        """
        Run the next slice; return the refit's (chain, correction) pairs once it has ended.

        None while it runs, when none is in flight, or when its model is stale (another
        generation).  `wait` runs it to the end.
        """
        if self._steps is None:
            return None
        done = False
        while not done:
            done, _ = advance(self._steps)
            if not wait:
                break
        if not done:
            return None
        self._steps = None
        corrections = self._done()
        return corrections if self._generation == generation else None


class BackgroundRefit:
    """At most one refit in flight on a worker thread; its corrections, once done."""

    def __init__(self):
        self._executor: Optional[ThreadPoolExecutor] = None
        self._job: Optional[Future] = None
        self._generation = None

    def busy(self) -> bool:
        """Return whether a refit is in flight (finished ones count until taken)."""
        return self._job is not None

    def submit(self, decomp: Decomposition, chains: Sequence[int], refit: Refit,
               generation: int) -> None:
        """Run `refit` on a copy of `decomp` in the worker; the chains' corrections follow."""
        if self._job is not None:
            raise RuntimeError('a refit is already in flight')
        if self._executor is None:
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix='refit')
        model = copy.deepcopy(decomp)
        before = [model.chains[j].weights.copy() for j in chains]

        def run() -> List[Tuple[int, np.ndarray]]:
            run_steps(refit(model, False))
            return _corrections(model, chains, before)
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
