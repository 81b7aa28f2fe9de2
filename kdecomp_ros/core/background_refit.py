"""
Concurrent refits done beside learning, so that a live learner never waits for one.

The learner node answers joint states on the thread that learns, and a joint refit of the
replay memory (core.online, ~100 ms for paper5 PSOM) held every answer behind it.  Here the
refit runs on a copy of the model while learning goes on:

* `SlicedRefit` runs one slice of it (a few ms: core.joint_refit's steps) per learned
  sample, on the learner's thread.  Deterministic: the same samples give the same model.
* `ProcessRefit` runs it whole in a worker process at the lowest CPU priority (Linux's
  SCHED_IDLE; nice 19 elsewhere), so that it takes only the CPU that answering and learning
  leave: on a busy machine refits come later (and, one in flight at a time, less often),
  while answers never wait for them.  A process, not a thread: a worker thread holds the
  interpreter lock between numpy calls, so the learner's thread waited for it (measured
  worse than in place on 2 cores, docs/BENCHMARKS.md), and a low-priority thread holding
  that lock would stall it for as long as the scheduler left the thread waiting.

When a refit is done, its correction (the copy's weights after the refit minus before) is
added to the weights as they are by then: the replayed steps made meanwhile are kept, and
the correction is the one the refit would have made in place, some samples later.  A
correction for a model that was reset or shifted meanwhile (another `generation`) is
dropped.
"""

import copy
from dataclasses import dataclass
import os
import socket
from typing import Callable, List, Optional, Tuple

import numpy as np
from threadpoolctl import threadpool_limits

from .channel import Channel, Worker
from .decomposition import Decomposition
from .joint_refit import advance, run_steps, Steps

__all__ = ['Corrections', 'ProcessRefit', 'RefitJob', 'SlicedRefit']

# (chain, correction of its weights) for each learning chain of a finished refit.
Corrections = List[Tuple[int, np.ndarray]]


@dataclass(frozen=True)
class RefitJob:
    """One refit of `chains` to a memory, as data (it is sent to the worker process)."""

    method: Callable[..., Steps]        # core.joint_refit's gauss_newton / refit_chains steps
    q: np.ndarray
    T: np.ndarray
    chains: Tuple[int, ...]
    ridge: Tuple[np.ndarray, ...]
    anchors: Tuple[np.ndarray, ...]
    weights: np.ndarray

    def steps(self, model: Decomposition, sliced: bool) -> Steps:
        """Return the steps that refit `model` (sliced: each a few ms)."""
        return self.method(model, self.q, self.T, self.chains, self.ridge,
                           anchors=self.anchors, weights=self.weights, sliced=sliced)

    def chain_weights(self, model: Decomposition) -> List[np.ndarray]:
        """Return copies of the weights of the chains it refits."""
        return [model.chains[j].weights.copy() for j in self.chains]

    def corrections(self, model: Decomposition, before: List[np.ndarray]) -> Corrections:
        """Return what the refit changed: the chains' weights now minus `before`."""
        return [(j, model.chains[j].weights - b) for j, b in zip(self.chains, before)]

    def run(self, model: Decomposition) -> Corrections:
        """Refit `model` whole; return its corrections."""
        before = self.chain_weights(model)
        run_steps(self.steps(model, False))
        return self.corrections(model, before)


class SlicedRefit:
    """At most one refit in flight, on a copy of the model, a slice per call of `take`."""

    # Finishing the refit in flight takes its last slices, on the caller's thread: cheaper
    # than losing the refit that is due.
    finishes_in_caller = True

    def __init__(self):
        self._steps: Optional[Steps] = None
        self._done: Optional[Callable[[], Corrections]] = None
        self._generation = None

    def busy(self) -> bool:
        """Return whether a refit is in flight."""
        return self._steps is not None

    def submit(self, decomp: Decomposition, job: RefitJob, generation: int) -> None:
        """Start `job` on a copy of `decomp`; its slices run in the calls of `take`."""
        if self._steps is not None:
            raise RuntimeError('a refit is already in flight')
        model = copy.deepcopy(decomp)
        before = job.chain_weights(model)
        self._steps = job.steps(model, True)
        self._done = lambda: job.corrections(model, before)
        self._generation = generation

    def take(self, generation: int, wait: bool = False) -> Optional[Corrections]:
        """
        Run the next slice; return the refit's corrections once it has ended.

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

    def close(self) -> None:
        """Drop the refit in flight."""
        self._steps = None


def _serve(sock: socket.socket) -> None:
    """Refit each (model, job) received and answer its corrections: the worker process."""
    if hasattr(os, 'SCHED_IDLE'):       # Linux: runs only on a core nothing else wants
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    else:
        os.nice(19)
    channel = Channel(sock)
    with threadpool_limits(1, user_api='blas'):
        while True:
            channel.wait()
            try:
                jobs = channel.receive()
            except EOFError:                    # the learner is gone
                return
            for model, job in jobs:
                try:
                    channel.send(job.run(model))
                except Exception as exc:        # raised again in the learner (take)
                    channel.send(exc)


class ProcessRefit:
    """At most one refit in flight in a low-priority worker process; its corrections."""

    # Finishing the refit in flight means waiting for another process: a refit due while
    # one runs is skipped instead.
    finishes_in_caller = False

    def __init__(self):
        self._worker: Optional[Worker] = None
        self._busy = False
        self._generation = None

    def busy(self) -> bool:
        """Return whether a refit is in flight (finished ones count until taken)."""
        return self._busy

    def submit(self, decomp: Decomposition, job: RefitJob, generation: int) -> None:
        """Send `job` with a copy of `decomp` (pickled now) to the worker."""
        if self._busy:
            raise RuntimeError('a refit is already in flight')
        if self._worker is None:
            self._worker = Worker(_serve, (), 'kdecomp-refits')
        # Pickled now (a paper5 PSOM job is ~100 kB); what the socket cannot take yet is
        # written by the next calls of `take` (core.channel), which never wait for it.
        self._worker.channel.post((decomp, job))
        self._busy = True
        self._generation = generation

    def take(self, generation: int, wait: bool = False) -> Optional[Corrections]:
        """
        Return the finished refit's corrections, or None (none, not done, stale).

        `wait` blocks until the refit in flight is done.  An exception in the refit is
        raised here, in the learner's thread.
        """
        if not self._busy:
            return None
        channel = self._worker.channel
        results = channel.receive()
        while wait and not results:
            channel.wait()
            results = channel.receive()
        if not results:
            return None
        self._busy = False
        (result,) = results
        if isinstance(result, Exception):
            raise result
        return result if self._generation == generation else None

    def close(self) -> None:
        """Stop the worker process (it also stops by itself when the learner is gone)."""
        if self._worker is not None:
            self._worker.stop()
            self._worker = None
            self._busy = False
