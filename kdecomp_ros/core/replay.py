"""
A workspace-balanced memory of recent samples, replayed to make a trajectory look i.i.d.

A trajectory presents one small region of joint space for hundreds of samples; online
learning then fits that region and bends the rest of the map.  The memory keeps the latest
sample of each cell of a grid over the joint ranges (`bins` per joint), so replaying
random cells with each new sample gives about uniform weight to every visited region
however long the arm dwelt in it.  Samples older than `max_age` steps are dropped, so a
deformation's old data are forgotten within that time; `clear` forgets at once.
"""

from typing import List, Tuple

import numpy as np

__all__ = ['ReplayMemory']


class ReplayMemory:
    """Latest (q, T) per joint-space cell; `draw` returns random recent ones."""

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

    def add(self, q: np.ndarray, T: np.ndarray) -> None:
        """Store a sample as its cell's latest."""
        self._step += 1
        cell = np.floor((q - self.lower) / self.span * self.bins)
        key = tuple(np.clip(cell, 0, self.bins - 1).astype(int))
        if key not in self._cells:
            self._keys.append(key)
        self._undo = (key, self._cells.get(key))
        self._cells[key] = (q.copy(), T.copy(), self._step)

    def undo_add(self) -> None:
        """Take back the last `add` (its sample was refused): the cell's sample before it."""
        key, previous = self._undo
        if previous is not None:
            self._cells[key] = previous
        elif key in self._cells:
            del self._cells[key]
            self._keys.remove(key)

    def samples(self, limit: int) -> Tuple[np.ndarray, np.ndarray]:
        """Return up to `limit` random distinct samples not too old: q (M, n), T (M, 4, 4)."""
        live = [v for v in self._cells.values() if self._step - v[2] <= self.max_age]
        if len(live) > limit:
            live = [live[i] for i in self._rng.choice(len(live), limit, replace=False)]
        if not live:
            return np.empty((0, len(self.lower))), np.empty((0, 4, 4))
        return np.array([v[0] for v in live]), np.array([v[1] for v in live])

    def draw(self, count: int) -> List[Tuple[np.ndarray, np.ndarray]]:
        """Return up to `count` random stored samples, dropping the ones too old."""
        out = []
        for _ in range(count):
            while self._keys:
                i = int(self._rng.integers(len(self._keys)))
                key = self._keys[i]
                q, T, step = self._cells[key]
                if self._step - step <= self.max_age:
                    out.append((q, T))
                    break
                # Swap-remove the stale cell.
                self._keys[i] = self._keys[-1]
                self._keys.pop()
                del self._cells[key]
        return out
