"""
Smooth joint motion for live runs: what a robot at work does between its poses.

A real arm follows smooth trajectories, so its joint states and its tracker's poses change
continuously (the time offset between them is observable only then, and pairs interpolate
correctly).  `smooth_configuration` is one slow sinusoid per joint inside the given range:
the demo and the live tests command it as a stream of targets, and the benchmarks' driver
load (benchmarks/driver_load.py) publishes it.
"""

import numpy as np

__all__ = ['smooth_configuration']


def smooth_configuration(lower: np.ndarray, upper: np.ndarray, t, seed: int = 0,
                         amplitude: float = 0.8, frequency=(0.05, 0.15)) -> np.ndarray:
    """
    Return the configuration at time t (s) of slow sinusoids inside [lower, upper].

    t is one time (-> (n,)) or an array of times (-> (len(t), n)); the same seed gives the
    same frequencies and phases.
    """
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    rng = np.random.default_rng(seed)
    f = rng.uniform(*frequency, len(lower))              # Hz per joint
    phase = rng.uniform(0, 2 * np.pi, len(lower))
    mid, half = (lower + upper) / 2, (upper - lower) / 2
    t = np.asarray(t, dtype=float)[..., None]
    return mid + amplitude * half * np.sin(2 * np.pi * f * t + phase)
