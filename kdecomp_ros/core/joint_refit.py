"""
Joint least-squares refit of the learning chains over a set of samples (concurrent learning).

Concurrent learning (Algorithm 3) is bilinear: each chain's target depends on the others.
Per-sample normalised LMS moves each chain towards a target computed with the other chains
as they were, which on a trajectory re-fits one small region at a time.  A refit over a
workspace-balanced memory of samples instead solves, chain after chain with the others
fixed (alternating least squares, as trig's offline `refine_jointly`), the linear problem
min_W sum_i |h(q_i)^T W - target_i|^2 + ridge |W - W_now|^2: every visited region gets its
weight at once, and the ridge towards the current weights keeps the directions the samples
do not excite (regions not visited) where they are.
"""

from typing import Sequence

import numpy as np

from .decomposition import compose, Decomposition
from .learner import flatten_poses
from .se3 import invert

__all__ = ['refit_chains']


def refit_chains(decomp: Decomposition, q: np.ndarray, T: np.ndarray, chains: Sequence[int],
                 ridge: Sequence[np.ndarray], passes: int = 1) -> bool:
    """
    Refit `chains` to the samples q (M, n), T (M, 4, 4) by alternating least squares.

    `ridge[k]` (weights of chain chains[k],) is the diagonal of the pull towards the current
    weights.  Returns False, leaving the model unchanged, when a solution is not finite.
    """
    eye = np.broadcast_to(np.eye(4), (len(q), 4, 4))
    saved = [decomp.chains[j].weights.copy() for j in chains]
    for _ in range(passes):
        for j, pull in zip(chains, ridge):
            outputs = decomp.chain_outputs(q)
            prefix = compose([eye] + outputs[:j])
            suffix = compose([eye] + outputs[j + 1:])
            targets = flatten_poses(invert(prefix) @ T @ invert(suffix))
            chain = decomp.chains[j]
            x = q[:, decomp.slices[j]]
            H = np.array([chain.basis(xi) for xi in x])
            W = chain.weights.reshape(-1, 12)
            A = H.T @ H
            A[np.diag_indices_from(A)] += pull
            with np.errstate(all='ignore'):
                try:
                    W_new = np.linalg.solve(A, H.T @ targets + pull[:, None] * W)
                except np.linalg.LinAlgError:
                    W_new = np.full_like(W, np.nan)
            if not np.all(np.isfinite(W_new)):
                for k, weights in zip(chains, saved):
                    decomp.chains[k].weights = weights
                return False
            chain.weights = W_new.reshape(chain.weights.shape)
    return True
