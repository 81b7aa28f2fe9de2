"""
A workspace-balanced memory of recent samples, replayed to make a trajectory look i.i.d.

A trajectory presents one small region of joint space for hundreds of samples; online
learning then fits that region and bends the rest of the map.  The memory keeps one sample
per cell of a grid over the joint ranges (`bins` per joint), so replaying or refitting its
cells gives about uniform weight to every visited region however long the arm dwelt in it.

Each sample carries a weight (its measurement precision relative to a sample at rest: a
moving sample with a timing error is a noisier measurement).  A newer sample takes its
cell's place unless the one there weighs more once its age is counted (its weight falls
linearly to 0 at `max_age`): a pose taken at rest is not lost to the moving samples of the
arm leaving that cell, yet every cell's data are renewed within `max_age` steps.  Samples
older than `max_age` are dropped, so a deformation's old data are forgotten within that
time; `clear` forgets at once.
"""

from typing import List, Tuple

import numpy as np

__all__ = ['ReplayMemory']


class ReplayMemory:
    """Best recent (q, T, weight) per joint-space cell; `draw` returns random recent ones."""

    def __init__(self, lower: np.ndarray, upper: np.ndarray, bins: int, max_age: int,
                 seed: int = 0):
        if int(bins) < 1 or int(max_age) < 1:
            raise ValueError(f'replay memory needs bins >= 1 and max_age >= 1, got {bins} '
                             f'and {max_age}')
        self.lower = np.asarray(lower, dtype=float)
        self.span = np.asarray(upper, dtype=float) - self.lower
        self.bins = int(bins)
        self.max_age = int(max_age)
        self._rng = np.random.default_rng(seed)
        self.clear()

    def clear(self) -> None:
        """Forget every sample."""
        self._cells = {}
        self._keys: List[tuple] = []
        self._step = 0
        self._undo = (None, None)

    def __len__(self) -> int:
        """Return the number of cells holding a sample."""
        return len(self._cells)

    def _live_weight(self, entry: tuple) -> float:
        """Return a stored sample's weight discounted for its age (0 once too old)."""
        return entry[3] * max(0.0, 1.0 - (self._step - entry[2]) / self.max_age)

    def add(self, q: np.ndarray, T: np.ndarray, weight: float = 1.0) -> bool:
        """Store a sample in its cell unless the cell holds a weightier one; return if stored."""
        self._step += 1
        cell = np.floor((q - self.lower) / self.span * self.bins)
        key = tuple(np.clip(cell, 0, self.bins - 1).astype(int))
        previous = self._cells.get(key)
        self._undo = (None, None)
        if previous is not None and self._live_weight(previous) > weight:
            return False
        if previous is None:
            self._keys.append(key)
        self._undo = (key, previous)
        self._cells[key] = (q.copy(), T.copy(), self._step, float(weight))
        return True

    def undo_add(self) -> None:
        """Take back the last `add` (its sample was refused): the cell's sample before it."""
        key, previous = self._undo
        self._undo = (None, None)
        if key is None:
            return
        if previous is not None:
            self._cells[key] = previous
        else:
            del self._cells[key]
            self._keys.remove(key)

    def samples(self, limit: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return up to `limit` random distinct live samples: q (M, n), T (M, 4, 4), weights (M,).

        The weights are the stored ones (not discounted for age): age decides only which
        sample a cell keeps, a refit counts every kept sample at its precision.
        """
        live = [v for v in self._cells.values() if self._step - v[2] <= self.max_age]
        if len(live) > limit:
            live = [live[i] for i in self._rng.choice(len(live), limit, replace=False)]
        if not live:
            return np.empty((0, len(self.lower))), np.empty((0, 4, 4)), np.empty(0)
        return (np.array([v[0] for v in live]), np.array([v[1] for v in live]),
                np.array([v[3] for v in live]))

    def draw(self, count: int) -> List[Tuple[np.ndarray, np.ndarray, float]]:
        """Return up to `count` random stored (q, T, weight), dropping the ones too old."""
        out = []
        for _ in range(count):
            while self._keys:
                i = int(self._rng.integers(len(self._keys)))
                key = self._keys[i]
                q, T, step, weight = self._cells[key]
                if self._step - step <= self.max_age:
                    out.append((q, T, weight))
                    break
                # Swap-remove the stale cell.
                self._keys[i] = self._keys[-1]
                self._keys.pop()
                del self._cells[key]
        return out
