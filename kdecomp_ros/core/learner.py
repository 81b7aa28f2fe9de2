"""
The interface every learner of one chain implements (PSOM, GMM, ...).

A learner approximates one kinematic function of a chain: k joint values -> a 4x4 pose.
It is told only the joint ranges.  Outputs are raw (the 12 learned numbers, rotation not
orthonormalised); the decomposition applies Gram-Schmidt where the paper does.
"""

from typing import Protocol

import numpy as np

__all__ = ['ChainLearner', 'flatten_poses', 'unflatten_poses']


class ChainLearner(Protocol):
    """What the decomposition and the training schemes need from a learner."""

    kind: str
    lower: np.ndarray
    upper: np.ndarray

    @property
    def n_inputs(self) -> int:
        """Return the number of joints of the chain."""

    @property
    def supports_online(self) -> bool:
        """Tell whether `learn` (online updates) is available."""

    def training_inputs(self) -> np.ndarray:
        """Return the configurations (M, k) the offline phase should visit for this chain."""

    def fit(self, q: np.ndarray, T: np.ndarray) -> None:
        """Offline fit from inputs (M, k) and target poses (M, 4, 4)."""

    def predict(self, q: np.ndarray) -> np.ndarray:
        """Return raw outputs (N, 4, 4) for inputs (N, k)."""

    def derivative(self, q: np.ndarray) -> np.ndarray:
        """Return partial derivatives of the raw output, (N, k, 4, 4)."""

    def learn(self, q: np.ndarray, T: np.ndarray, rate: float) -> None:
        """One online update towards target T (4, 4) at input q (k,)."""

    def to_arrays(self) -> dict:
        """Return everything needed to rebuild the learner, as plain numeric/str arrays."""


def flatten_poses(T: np.ndarray) -> np.ndarray:
    """(..., 4, 4) -> (..., 12): the rotation and translation rows that are learned."""
    return T[..., :3, :].reshape(*T.shape[:-2], 12)


def unflatten_poses(x: np.ndarray) -> np.ndarray:
    """(..., 12) -> (..., 4, 4) with last row (0, 0, 0, 1)."""
    out = np.zeros(x.shape[:-1] + (4, 4))
    out[..., :3, :] = x.reshape(*x.shape[:-1], 3, 4)
    out[..., 3, 3] = 1.0
    return out
