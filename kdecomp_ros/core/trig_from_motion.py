"""
Trig decomposition from scratch from arbitrary motion: no offline phase, no starting model.

The composed model N1(q1) ... Nd(qd) is multilinear in the chains' weights: linear in each
chain's weights with the others fixed, so all chains are fitted together by alternating
least squares (`refine_jointly`) on whatever (q, pose) pairs the robot's normal motion gave.
The product has a gauge freedom (paper Appendix A): N_j G and G^-1 N_{j+1} compose to the
same pose for any constant rigid G.  It is fixed as the decomposition defines the chains
(Section II, K form): every chain after the first is the identity at its reference
configuration, so N1(q1) = K(q1, ref) and the model means what an offline-trained one does.

One chain per joint first.  Section II applies the decomposition recursively, "n being the
limit": a revolute joint's K2 is affine in (1, cos q, sin q), so the finest decomposition
has 36 weights per joint where a k-joint trig chain has 12 * 3^k (paper8, 2 chains: 288
instead of 1944).  Trajectory motion (a line through joint space per target) excites the
3^k tensor-product features of a long chain poorly, and with noisy poses the unknowns the
motion hardly determines take up the noise: paper8, 2000 pairs over 3 minutes, 1 mm / 0.5
deg noise, a uniform test set: 3.1 mm fitting the two 4-joint chains directly, 0.37 mm
through the one-joint chains.  Each of the decomposition's chains is then the product of its
joints' factors, which lies in its own trig span (every entry multilinear in the joints'
(1, cos, sin)), so it is fitted on its grid nodes with no loss beyond rounding.

Initialisation: every chain at the identity.  The first ALS pass then fits N1 to all poses
(each pose seen as if the later chains were at their reference), chain 2 to N1^-1 T, and so
on: a model that is already right where the later chains sit near their reference, from
which ALS converges (about 10-30 passes on paper8).
"""

from typing import Tuple

import numpy as np

from .decomposition import compose, Decomposition
from .learner import flatten_poses
from .se3 import gram_schmidt, invert
from .trig import refine_jointly, TrigLearner

__all__ = ['fit_trig_from_motion', 'fix_gauge']

# Nodes per joint of the one-joint chains: the fewest the trig learner takes (their nodes
# only check the basis; no grid is visited).
_JOINT_NODES = 3
# ALS from the identity needs more passes than the refinement of a fitted model; it stops
# when a pass lowers the weighted residual by less than this fraction.
_PASSES = 100
_TOLERANCE = 1e-6
# Line search along each ALS step: multiples of the step tried in turn while the cost falls.
_STEP_FACTORS = (2.0, 4.0, 8.0, 16.0, 32.0, 64.0)


def _identity_weights(chain: TrigLearner) -> np.ndarray:
    """Return weights whose raw output is the identity everywhere (constant feature only)."""
    weights = np.zeros((chain.features, 12))
    weights[0, [0, 5, 10]] = 1.0 / np.prod([A[0, 0] for A in chain.transforms])
    return weights


def _left_multiply(chain: TrigLearner, G: np.ndarray) -> None:
    """Replace the chain's raw output N by G N (G a 4x4 rigid transform), exactly."""
    # Raw output rows: M = [A | b] (3x4, over the features), bottom row (0 0 0 1) fixed.
    # G N = [R A | R b + t]: the rotation mixes the rows of every feature's weights, and t
    # goes into the constant feature's position column.
    W = chain.weights.reshape(-1, 3, 4)
    W = np.einsum('rc,fcb->frb', G[:3, :3], W)
    W[0, :, 3] += G[:3, 3] * _identity_weights(chain)[0, 0]
    chain.weights = W.reshape(-1, 12)


def _right_multiply(chain: TrigLearner, G: np.ndarray) -> None:
    """
    Replace the chain's raw output N by N G (G a 4x4 rigid transform).

    Exact for the orthonormalised output when N is rigid (a fitted model of a consistent
    robot); Gram-Schmidt commutes with rotations on the left only, so for a raw output far
    from rigid the orthonormalised N G differs from GS(N) G by that non-rigid part.
    """
    # [A | b] [[R, t], [0, 1]] = [A R | A t + b]: linear in the weights of every feature.
    W = chain.weights.reshape(-1, 3, 4)
    out = np.empty_like(W)
    out[:, :, :3] = W[:, :, :3] @ G[:3, :3]
    out[:, :, 3] = W[:, :, :3] @ G[:3, 3] + W[:, :, 3]
    chain.weights = out.reshape(-1, 12)


def fix_gauge(decomp: Decomposition) -> None:
    """
    Move the gauge so that every chain after the first is the identity at its reference.

    For j = 2 ... d in turn, G = N_j(ref_j) goes to the chain before: N_{j-1} G and
    G^-1 N_j.  The composed model is unchanged (up to rounding).
    """
    for j in range(1, decomp.d):
        chain = decomp.chains[j]
        G = gram_schmidt(chain.predict(decomp.reference[decomp.slices[j]]))[0]
        _right_multiply(decomp.chains[j - 1], G)
        _left_multiply(chain, invert(G))


def _weights(decomp: Decomposition) -> list:
    return [chain.weights.copy() for chain in decomp.chains]


def _set_weights(decomp: Decomposition, weights: list) -> None:
    for chain, w in zip(decomp.chains, weights):
        chain.weights = w


def _cost(decomp: Decomposition, q: np.ndarray, T: np.ndarray, scale: np.ndarray) -> float:
    """Return the weighted squared residual (rotation entries, then positions, by `scale`)."""
    residual = T - decomp.predict(q)
    return float(np.sum(residual[:, :3, :3] ** 2) * scale[0]
                 + np.sum(residual[:, :3, 3] ** 2) * scale[1])


def _extrapolate(decomp: Decomposition, q, T, before: list, scale) -> float:
    """
    Move along the last ALS step (before -> now) as far as the cost keeps falling.

    ALS on a bilinear model converges linearly and slowly (about 11 % per pass from the
    identity on paper8) but along a steady direction, so doubling the step until the cost
    rises recovers most of the remaining way (the line search of accelerated ALS).
    """
    after = _weights(decomp)
    best, best_cost = after, _cost(decomp, q, T, scale)
    for factor in _STEP_FACTORS:
        trial = [b + factor * (a - b) for a, b in zip(after, before)]
        _set_weights(decomp, trial)
        cost = _cost(decomp, q, T, scale)
        if not cost < best_cost:
            break
        best, best_cost = trial, cost
    _set_weights(decomp, best)
    return best_cost


def _one_chain_per_joint(decomp: Decomposition) -> Decomposition:
    """Return the finest decomposition of `decomp`'s joints: an untrained chain per joint."""
    first = decomp.chains[0]
    chains = [TrigLearner([lo], [hi], [_JOINT_NODES], first.spacing)
              for lo, hi in zip(decomp.lower, decomp.upper)]
    return Decomposition(chains, decomp.reference, decomp.joint_names, decomp.variant)


def _alternate(decomp: Decomposition, q: np.ndarray, T: np.ndarray, max_passes: int,
               tolerance: float) -> Tuple[int, bool]:
    """Fit every chain from the identity by ALS passes with line search; (passes, converged)."""
    for chain in decomp.chains:
        chain.weights = _identity_weights(chain)
    converged = False
    for passes in range(1, max_passes + 1):
        # The pass's weights, as refine_jointly sets them: the inverse residual variances
        # of rotation entries and positions, so the cost is unit-free and each pass (ALS
        # step, line search) lowers it.
        residual = T - decomp.predict(q)
        scale = 1.0 / np.maximum([np.mean(residual[:, :3, :3] ** 2),
                                  np.mean(residual[:, :3, 3] ** 2)], np.finfo(float).tiny)
        cost = _cost(decomp, q, T, scale)
        before = _weights(decomp)
        refine_jointly(decomp, q, T, max_passes=1)
        converged = cost - _extrapolate(decomp, q, T, before, scale) <= tolerance * cost
        if converged:
            break
    return passes, converged


def _compose_chains(decomp: Decomposition, joints: Decomposition, q: np.ndarray) -> None:
    """
    Set each chain of `decomp` to the product of its joints' chains in `joints`.

    The product is in the chain's trig span, so the least squares on its grid nodes (a
    full-rank design) reproduces it; the information matrix (the online RLS prior) is that
    of the observed configurations, as a fit to them leaves it.
    """
    for chain, block in zip(decomp.chains, decomp.slices):
        nodes = chain.training_inputs()
        product = compose([gram_schmidt(joints.chains[i].predict(nodes[:, [k]]))
                           for k, i in enumerate(range(block.start, block.stop))])
        chain.weights = np.linalg.lstsq(chain.design(nodes), flatten_poses(product),
                                        rcond=None)[0]
        phi = chain.design(q[:, block])
        floor = max(chain.ridge_used, chain.prior_information)
        chain.information = phi.T @ phi + floor * np.eye(chain.features)


def fit_trig_from_motion(decomp: Decomposition, q: np.ndarray, T: np.ndarray,
                         max_passes: int = _PASSES,
                         tolerance: float = _TOLERANCE) -> Tuple[int, bool]:
    """
    Fit every trig chain of `decomp` from scratch to observed pairs q (M, n), T (M, 4, 4).

    Any configurations do, as long as together they move every joint through 3 distinct
    values (else the least squares is singular: a ValueError that says so).  The fit is on
    one chain per joint (module docstring): each pass is one ALS pass (`refine_jointly`)
    and a line search along it; it stops when a pass lowers the cost by less than
    `tolerance` (relative).  Returns the number of passes and whether it converged within
    `max_passes`.
    """
    if not all(isinstance(c, TrigLearner) for c in decomp.chains):
        raise ValueError('fitting from motion needs trig learners for every chain')
    q = np.atleast_2d(np.asarray(q, dtype=float))
    T = np.asarray(T, dtype=float)
    joints = _one_chain_per_joint(decomp)
    passes, converged = _alternate(joints, q, T, max_passes, tolerance)
    _compose_chains(decomp, joints, q)
    fix_gauge(decomp)
    return passes, converged
