"""Helpers shared by the reproduction experiments: grid ladders, batched arms, memory, seeds."""

import resource
import time
import tracemalloc
from typing import List, Sequence

import numpy as np

from ..core.robot import Robot

__all__ = ['BatchedArm', 'Stopwatch', 'grid_label', 'grid_ladder', 'interleaved_order',
           'peak_rss_mb', 'test_sets', 'TracedPeak']

# Configurations per forward-kinematics call when sweeping big grids (bounded memory).
FK_BATCH = 1 << 15


def interleaved_order(sizes: Sequence[int]) -> List[int]:
    """
    Joint indices taking turns over the chains: for 4,4 -> 0,4,1,5,2,6,3,7.

    Growing a grid one joint at a time in this order keeps the chains of a decomposition
    equally fine, so the same per-joint grid serves the single network and the chains.
    """
    starts = np.cumsum([0] + list(sizes))[:-1]
    order = []
    for i in range(max(sizes)):
        for start, size in zip(starts, sizes):
            if i < size:
                order.append(int(start + i))
    return order


def grid_ladder(n: int, gmin: int, gmax: int, order: Sequence[int],
                max_nodes: float = np.inf, step: int = 1) -> List[List[int]]:
    """
    Per-joint grids from gmin**n to gmax**n, one joint refined at a time in `order`.

    These are the mixed grids of the paper's labels (e.g. 5,5,5,5,4,4,4,4).  `step` keeps
    every step-th mixed grid (uniform grids are always kept); grids with more than
    `max_nodes` nodes are dropped.
    """
    grid = [gmin] * n
    out = [list(grid)]
    for g in range(gmin, gmax):
        for k, j in enumerate(order):
            grid[j] = g + 1
            if k == len(order) - 1 or (k + 1) % step == 0:
                out.append(list(grid))
    return [g for g in out if np.prod(g, dtype=float) <= max_nodes]


def grid_label(grid: Sequence[int], sizes: Sequence[int]) -> str:
    """Label a grid the paper's way: nodes per joint, a comma between the chains ('5544,5544')."""
    parts, start = [], 0
    for size in sizes:
        parts.append(''.join(str(g) for g in grid[start:start + size]))
        start += size
    return ','.join(parts)


class BatchedArm:
    """A noise-free simulated arm that evaluates the FK in bounded batches; counts samples."""

    def __init__(self, robot: Robot, batch: int = FK_BATCH):
        self.robot = robot
        self.batch = batch
        self.samples = 0

    def observe(self, q: np.ndarray) -> np.ndarray:
        """Observed poses at q (N, n), computed FK_BATCH configurations at a time."""
        q = np.atleast_2d(q)
        self.samples += len(q)
        out = np.empty((len(q), 4, 4))
        for start in range(0, len(q), self.batch):
            out[start:start + self.batch] = self.robot.fk(q[start:start + self.batch])
        return out


def test_sets(robot: Robot, seeds: Sequence[int], size: int):
    """One uniform random test set (q, T) per seed, inside the joint ranges."""
    sets = []
    for seed in seeds:
        q = robot.random_configurations(size, np.random.default_rng(seed))
        sets.append((q, robot.fk(q)))
    return sets


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far, in MB (ru_maxrss is in kB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


class TracedPeak:
    """Context manager: peak memory allocated by Python and numpy inside the block, in MB."""

    def __enter__(self):
        self._was_tracing = tracemalloc.is_tracing()
        if not self._was_tracing:
            tracemalloc.start()
        tracemalloc.reset_peak()
        self._base = tracemalloc.get_traced_memory()[0]
        self.peak_mb = 0.0
        return self

    def __exit__(self, *exc):
        self.peak_mb = (tracemalloc.get_traced_memory()[1] - self._base) / 2 ** 20
        if not self._was_tracing:
            tracemalloc.stop()
        return False


class Stopwatch:
    """Context manager measuring wall time in seconds."""

    def __enter__(self):
        self._start = time.perf_counter()
        self.seconds = 0.0
        return self

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self._start
        return False
