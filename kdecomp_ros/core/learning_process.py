"""
Online learning in a worker process of its own, so that a live learner's answers never wait.

The learner node answers joint states (1 kHz) on the thread that also learned every pair
(250 Hz).  A concurrent learning step costs ~1.7 ms of CPU per pair (paper5 PSOM with its
refits, docs/RATES.md), so the answers behind it were shed.  Only one thread of a Python
process runs at a time, so only another process can learn beside the answers.  Here an
`OnlineLearner` lives in a worker process:

* `learn` sends the pair and returns at once.  The worker learns the pairs in order; when
  more than `backlog` wait (it cannot keep up), it drops the oldest and counts them.
* The worker reports the model's weights, its counters and the pairs it learned, refused
  and dropped, at most every `report_period` s and when it has nothing left to learn.
  `update` gives the newest weights to the caller's model, which predicts with them: the
  caller's model is a few ms (a few pairs) behind the worker's.
* The worker refits in place: no answer waits for it.  So it learns exactly what an
  OnlineLearner in the caller would learn from the same pairs.
* The caller never blocks on the worker.  At most `_IN_FLIGHT` pairs are sent that the
  worker has not read (far less than the socket's buffer holds); beyond that a pair is
  dropped and counted, as it is when the worker is stopped.  Reports are read only when
  complete (core.channel): the worker runs at a lower priority, and waiting for the rest
  of a report it is writing would wait for the scheduler.
* `reset` replaces the model (after an offline phase).  Reports about the old model still
  count what was learned, but their weights are dropped.
"""

from collections import deque
from dataclasses import dataclass
import os
import socket
import time
import traceback
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from threadpoolctl import threadpool_limits

from .channel import Channel, Worker
from .decomposition import Decomposition
from .online import OnlineLearner

__all__ = ['LearningProcess']

# Pairs sent that the worker has not read yet, at most: ~0.5 kB each, well inside the
# ~200 kB a local socket pair buffers, so sending never waits for the worker.
_IN_FLIGHT = 128
# The worker's CPU priority below the node's: when the cores are short, the answers come
# first and learning falls behind (its backlog sheds, counted).
_NICE = 10
# s between the worker's reports while it has pairs waiting (when idle it reports at once).
_REPORT_PERIOD = 0.01


@dataclass(frozen=True)
class _Report:
    """What the worker learned since its last report, and the model's weights now."""

    generation: int                 # the model it learned (bumped by every reset)
    read: int                       # pairs read so far, of every generation
    idle: bool                      # nothing left waiting when it was sent
    weights: List[np.ndarray]       # one array per chain
    counters: Dict[str, float]      # OnlineLearner.counters
    learned: int
    refused: int
    dropped: int


class _Worker:
    """The worker process's loop: read every pair waiting, learn the oldest, report."""

    def __init__(self, channel: Channel, backlog: int, report_period: float, options: dict):
        self.channel = channel
        self.backlog = backlog
        self.options = options
        self.report_period = report_period
        self.learner: Optional[OnlineLearner] = None
        self.generation = 0
        self.read = 0
        self.waiting: deque = deque()
        self.tally = [0, 0, 0]          # learned, refused, dropped since the last report
        self.unreported = False
        self.reported = time.monotonic()

    def run(self) -> None:
        try:
            while True:
                if not self.waiting:
                    # Idle: wait for a pair, or until a report is due.
                    due = (None if not self.unreported else
                           max(0.0, self.reported + self.report_period - time.monotonic()))
                    if not self.channel.wait(due):
                        self.report()
                        continue
                # Everything that arrived, so that the backlog drops the oldest pairs.
                for message in self.channel.receive():
                    self.take(message)
                if self.waiting:
                    self.learn()
                if self.unreported and (not self.waiting or time.monotonic() - self.reported
                                        >= self.report_period):
                    self.report()
        except EOFError:                    # the learner is gone
            return

    def take(self, message: tuple) -> None:
        if message[0] == 'reset':
            _, self.generation, decomp = message
            self.learner = OnlineLearner(decomp, **self.options)
            self.tally[2] += len(self.waiting)      # pairs for the model replaced
            self.waiting.clear()
            self.unreported = True
            return
        if message[0] == 'retime':
            if self.learner is not None:
                self.learner.retime(message[1])
            return
        _, generation, q, T, mode, rates, stamp, velocity = message
        self.read += 1
        self.unreported = True
        if generation != self.generation:
            self.tally[2] += 1              # sent for a model replaced since
            return
        self.waiting.append((q, T, mode, rates, stamp, velocity))
        if len(self.waiting) > self.backlog:
            self.waiting.popleft()
            self.tally[2] += 1

    def learn(self) -> None:
        q, T, mode, rates, stamp, velocity = self.waiting.popleft()
        learned = self.learner.learn(q, T, mode, rates, stamp=stamp, velocity=velocity)
        if learned is not None:         # None: held, or only fed the lag estimate
            self.tally[0 if learned else 1] += 1
        self.unreported = True

    def report(self) -> None:
        learner = self.learner
        self.channel.send(_Report(
            self.generation, self.read, not self.waiting,
            [c.weights for c in learner.decomp.chains] if learner else [],
            dict(learner.counters) if learner else {}, *self.tally))
        self.tally = [0, 0, 0]
        self.unreported = False
        self.reported = time.monotonic()


def _serve(sock: socket.socket, backlog: int, report_period: float, options: dict) -> None:
    """Run the worker; an error is sent to the learner, raised there by `update`."""
    os.nice(_NICE)
    channel = Channel(sock)
    with threadpool_limits(1, user_api='blas'):
        try:
            _Worker(channel, backlog, report_period, options).run()
        except Exception:
            channel.send(RuntimeError('the learning process failed:\n'
                                      + traceback.format_exc()))


class LearningProcess:
    """
    An OnlineLearner of `decomp` in a worker process: pairs go in, weights come back.

    `backlog` is how many pairs may wait in the worker, the oldest dropped beyond it;
    `options` are the worker's OnlineLearner options (its defaults where not given).
    Totals over its life: `learned`, `refused` and `dropped` (by the worker's backlog, or
    here when the worker has `_IN_FLIGHT` pairs unread), as of the last `update`;
    `counters` are the current model's OnlineLearner counters.
    """

    def __init__(self, decomp: Decomposition, backlog: int = 50,
                 report_period: float = _REPORT_PERIOD, **options):
        if int(backlog) < 1:
            raise ValueError(f'backlog must be >= 1, got {backlog}')
        self.options = dict(options)
        self._worker: Optional[Worker] = Worker(
            _serve, (int(backlog), float(report_period), self.options), 'kdecomp-learning')
        self._channel = self._worker.channel
        self._generation = 0
        self._sent = 0
        self._read = 0
        self._idle = True
        self.learned = self.refused = self.dropped = 0
        self._returned = (0, 0, 0)          # the totals at the last `update`
        self.counters: Dict[str, float] = {}
        self.reset(decomp)

    def reset(self, decomp: Decomposition) -> None:
        """Learn `decomp` from now on (a copy is sent); pairs sent before are dropped."""
        self.decomp = decomp
        self._generation += 1
        self.counters = {}
        self._idle = False
        self._channel.post(('reset', self._generation, decomp))

    def learn(self, q: np.ndarray, T: np.ndarray, mode: str,
              rates: Optional[Sequence[float]] = None, outputs=None,
              stamp: Optional[float] = None, velocity: Optional[np.ndarray] = None) -> None:
        """Send a pair to be learned in `mode`; counted in the totals once it is done."""
        self._take_reports()            # how many the worker has read; `update` counts
        if self._sent - self._read >= _IN_FLIGHT:
            self.dropped += 1
            return
        rates = None if rates is None else list(rates)
        self._channel.post(('learn', self._generation, np.asarray(q, dtype=float),
                            np.asarray(T, dtype=float), mode, rates, stamp,
                            None if velocity is None else np.asarray(velocity, dtype=float)))
        self._sent += 1
        self._idle = False

    def retime(self, seconds: float) -> None:
        """Tell the learner the pairing's time offset grew by `seconds` (OnlineLearner.retime)."""
        self._channel.post(('retime', float(seconds)))

    def update(self) -> Tuple[int, int, int]:
        """
        Take the worker's reports: give the model its newest weights, add to the totals.

        Returns (learned, refused, dropped) since the last call.  An error in the worker is
        raised here.
        """
        self._take_reports()
        totals = (self.learned, self.refused, self.dropped)
        since = tuple(now - then for now, then in zip(totals, self._returned))
        self._returned = totals
        return since

    def _take_reports(self) -> None:
        """Apply the reports that arrived: the totals, and the newest weights of this model."""
        newest = None
        try:
            reports = self._channel.receive()
        except EOFError:
            raise RuntimeError('the learning process is gone') from None
        for report in reports:
            if isinstance(report, Exception):
                raise report
            self._read = report.read
            self.learned += report.learned
            self.refused += report.refused
            self.dropped += report.dropped
            if report.generation == self._generation:
                newest = report
        if newest is not None:
            for chain, weights in zip(self.decomp.chains, newest.weights):
                chain.weights = weights
            self.counters = newest.counters
            self._idle = newest.idle and self._read == self._sent

    def wait(self, timeout: float = 30.0) -> None:
        """Wait until every pair sent is learned and its weights are in the model."""
        end = time.monotonic() + timeout
        self._take_reports()
        while not self._idle:
            if not self._channel.wait(max(0.0, end - time.monotonic())):
                raise TimeoutError(f'the learning process did not finish in {timeout} s')
            self._take_reports()

    def close(self) -> None:
        """Stop the worker process (it also stops by itself when the learner is gone)."""
        if self._worker is not None:
            self._worker.stop()
            self._worker = None
