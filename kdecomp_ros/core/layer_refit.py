"""
The deformation layer's refit over its window of recent samples, in slices (no rclpy).

An opened layer (core.deformation_layer, after a shift) is refitted every `refit_every`
samples by one Gauss-Newton step over the last samples (core.online,
`OnlineLearner._refit_layer`).  Over a full window (2,000 samples) that step took 16-33 ms
for paper5 (`benchmarks/online_cost.py`), and a live learner answers no joint state
meanwhile.  Its normal equations are sums over the samples, so here they are summed a
slice of `SLICE` samples at a time: run whole they are the refit in place; run a slice
per learned sample (`refits: sliced`) on a copy of the model they hold the caller ~1 ms
each, and the step is taken when the last slice is done.
"""

from dataclasses import dataclass
from typing import Generator, List

import numpy as np

from .decomposition import compose, Decomposition
from .deformation_layer import DeformationLayer
from .learner import flatten_poses

__all__ = ['LayerNormals', 'layer_refit_steps', 'pose_velocities', 'SLICE', 'VELOCITY_STEP']

# Samples per slice: ~1 ms of paper5 PSOM, and a full window in 16 slices, fewer than the
# refit_every (50) samples between two refits.
SLICE = 128
# s over which the pose velocity of a sample with the joints' velocity is differenced.
VELOCITY_STEP = 1e-3


@dataclass(frozen=True)
class LayerNormals:
    """The normal equations of one Gauss-Newton step of the layer, and its residuals' sums."""

    information: np.ndarray         # J^T W J + the prior's inverse, (p, p)
    gradient: np.ndarray            # J^T W e, (p,)
    gram: np.ndarray                # J^T J, unweighted (the convergence test's step size)
    squared_error: float            # e^T e
    rows: int                       # 12 per sample

    def step(self, free: np.ndarray) -> np.ndarray:
        """Return the step dx (p,) that solves them within the span of `free` (p, r)."""
        return free @ np.linalg.solve(free.T @ self.information @ free, free.T @ self.gradient)

    def covariance(self, free: np.ndarray) -> np.ndarray:
        """Return the step's covariance matrix (p, p), within the span of `free` (p, r)."""
        return free @ np.linalg.inv(free.T @ self.information @ free) @ free.T

    def converged(self, dx: np.ndarray) -> bool:
        """
        Return whether dx is no larger than the window's noise alone moves the fit by.

        sqrt(p / rows) times its residuals: mean (J dx)^2 <= mean e^2 p / rows.
        """
        return float(dx @ self.gram @ dx) <= self.squared_error * len(dx) / self.rows


def pose_velocities(outputs: List[np.ndarray], before: List[np.ndarray]) -> np.ndarray:
    """Return the model's pose velocities J q' (M, 12): chain outputs at q, q - dt q'."""
    return (flatten_poses(compose(outputs)) - flatten_poses(compose(before))) / VELOCITY_STEP


def layer_refit_steps(decomp: Decomposition, layer: DeformationLayer, q: np.ndarray,
                      T: np.ndarray, precision: np.ndarray, joint_rate: np.ndarray,
                      index: np.ndarray, lag: float, with_lag: bool,
                      prior: np.ndarray) -> Generator[None, None, LayerNormals]:
    """
    Sum the layer's normal equations over the samples (q, T), yielding after each slice.

    At the model `decomp` as it is (a copy, when sliced), with the poses taken back by the
    layer's `lag`.  `precision` (M, 12): each row's inverse noise variance; `joint_rate`
    (M, n): the joints' rate a sample was taken with (zeros: none, no pose velocity);
    `index`: the layer's numbers refitted, and the lag too `with_lag` (its column the
    model's pose velocity); `prior` (p,): their prior variances.  The pose velocities are
    the current model's: those of the model a sample was learned with are off by what the
    layer has learned since (ur5 trig, encoders +5 deg, +4 ms: the lag 3.14 ms after
    1,000 samples, 3.98 so).  Returns the sums (LayerNormals) when done.
    """
    p = len(prior)
    information, gradient, gram = np.diag(1.0 / prior), np.zeros(p), np.zeros((p, p))
    squared_error = 0.0
    for start in range(0, len(q), SLICE):
        part = slice(start, start + SLICE)
        outputs = decomp.chain_outputs(q[part])
        rate = joint_rate[part]
        velocity = (pose_velocities(outputs, decomp.chain_outputs(q[part] - VELOCITY_STEP * rate))
                    if np.any(rate) else np.zeros((len(rate), 12)))
        J = layer.jacobian(decomp, q[part], outputs, index)
        error = flatten_poses(T[part]) - flatten_poses(compose(outputs)) - velocity * lag
        if with_lag:
            J = np.concatenate([J, velocity[:, :, None]], axis=2)
        J, error = J.reshape(-1, p), error.ravel()
        weighted = J.T * precision[part].ravel()
        information += weighted @ J
        gradient += weighted @ error
        gram += J.T @ J
        squared_error += float(error @ error)
        yield
    return LayerNormals(information, gradient, gram, squared_error, 12 * len(q))
