"""Timing helper shared by the benchmark scripts."""

import time

import numpy as np


def median_seconds(fn, repeats: int = 5) -> float:
    """Return the median wall time of `repeats` calls of fn() (noise-robust on shared boxes)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))
