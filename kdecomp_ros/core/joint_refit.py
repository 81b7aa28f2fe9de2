"""
Joint least-squares refit of the learning chains over a set of samples (concurrent learning).

Concurrent learning (Algorithm 3) is bilinear: each chain's target depends on the others.
Per-sample normalised LMS moves each chain towards a target computed with the other chains
as they were, which on a trajectory re-fits one small region at a time.  A refit over a
workspace-balanced memory of samples instead solves, chain after chain with the others
fixed (alternating least squares, as trig's offline `refine_jointly`), the linear problem
min_W sum_i w_i |h(q_i)^T W - target_i|^2 + ridge |W - W_anchor|^2: every visited region
gets its weight at once, and the ridge towards the anchor keeps the directions the samples do
not excite (regions not visited) where they are.  The row weights w_i are the samples'
precisions.  The anchor is the current model by default; a caller that refits the same
samples again and again passes a fixed anchor instead, so that the repeated refits converge
to one regularised solution rather than, step by step, to the plain least squares of the
samples (which amplifies their noise in the directions they barely excite).

`gauss_newton_refit` solves the same problem for all learning chains at once on the composed
pose (the product of the raw chain outputs, bilinear): alternating least squares
zig-zags when the chains' corrections are coupled, as after an encoder shift, while a joint
step converges like Newton's method.  Its normal matrix has 12 sum_j p_j rows, so it suits
small chains (paper5: 1800 weights for PSOM grid 5, 432 for trig); the base chain's block
splits into three equal ones, which makes the step about eight times cheaper than a
dense solve.
"""

from typing import Optional, Sequence

import numpy as np

from .decomposition import compose, Decomposition
from .learner import flatten_poses
from .se3 import invert

__all__ = ['gauss_newton_refit', 'refit_chains']


def refit_chains(decomp: Decomposition, q: np.ndarray, T: np.ndarray, chains: Sequence[int],
                 ridge: Sequence[np.ndarray], passes: int = 1,
                 anchors: Optional[Sequence[np.ndarray]] = None,
                 weights: Optional[np.ndarray] = None) -> bool:
    """
    Refit `chains` to the samples q (M, n), T (M, 4, 4) by alternating least squares.

    `ridge[k]` (weights of chain chains[k],) is the diagonal of the pull towards
    `anchors[k]` (that chain's weights, (p, 12); default its current weights); `weights`
    (M,) weighs the samples (default 1 each).  Returns False, leaving the model unchanged,
    when a solution is not finite.
    """
    eye = np.broadcast_to(np.eye(4), (len(q), 4, 4))
    saved = [decomp.chains[j].weights.copy() for j in chains]
    if anchors is None:
        anchors = [w.reshape(-1, 12) for w in saved]
    rows = np.ones(len(q)) if weights is None else np.asarray(weights, dtype=float)
    for _ in range(passes):
        for j, pull, anchor in zip(chains, ridge, anchors):
            outputs = decomp.chain_outputs(q)
            prefix = compose([eye] + outputs[:j])
            suffix = compose([eye] + outputs[j + 1:])
            targets = flatten_poses(invert(prefix) @ T @ invert(suffix))
            chain = decomp.chains[j]
            x = q[:, decomp.slices[j]]
            H = chain.design(x)
            Hw = H * rows[:, None]
            A = Hw.T @ H
            A[np.diag_indices_from(A)] += pull
            with np.errstate(all='ignore'):
                try:
                    W_new = np.linalg.solve(A, Hw.T @ targets + pull[:, None] * anchor)
                except np.linalg.LinAlgError:
                    W_new = np.full(anchor.shape, np.nan)
            if not np.all(np.isfinite(W_new)):
                for k, before in zip(chains, saved):
                    decomp.chains[k].weights = before
                return False
            chain.weights = W_new.reshape(chain.weights.shape)
    return True


def _raw_outputs(decomp: Decomposition, q: np.ndarray) -> list:
    """Return the chains' raw outputs (not orthonormalised), each (M, 4, 4)."""
    return [c.predict(q[:, s]) for c, s in zip(decomp.chains, decomp.slices)]


def _chain_jacobians(decomp: Decomposition, q: np.ndarray, chains: Sequence[int]):
    """
    Return the raw composed pose, its linear map per learning chain and the chains' bases.

    For chain j, L_j (M, 12, 12) maps a change of its raw output (12 numbers) to the change
    of the raw product Y_1 ... Y_d: prefix dY suffix.
    """
    raw = _raw_outputs(decomp, q)
    eye = np.broadcast_to(np.eye(4), (len(q), 4, 4))
    units = np.zeros((12, 4, 4))
    units.reshape(12, 16)[:, :12] = np.eye(12)
    maps, bases = [], []
    for j in chains:
        prefix = compose([eye] + raw[:j])
        suffix = compose([eye] + raw[j + 1:])
        dT = prefix[:, None] @ units[None] @ suffix[:, None]
        maps.append(flatten_poses(dT).transpose(0, 2, 1))
        chain = decomp.chains[j]
        bases.append(chain.design(q[:, decomp.slices[j]]))
    return compose(raw), maps, bases


def gauss_newton_refit(decomp: Decomposition, q: np.ndarray, T: np.ndarray,
                       chains: Sequence[int], ridge: Sequence[np.ndarray],
                       anchors: Optional[Sequence[np.ndarray]] = None,
                       weights: Optional[np.ndarray] = None, halvings: int = 4) -> bool:
    """
    One joint Gauss-Newton step of all `chains` on the composed pose's residual.

    Minimises sum_i w_i |T_i - Y1 ... Yd (q_i)|^2 + sum_j ridge_j |W_j - anchor_j|^2 (the
    anchors default to the current weights) over every learning chain's weights at once,
    so corrections two chains share (the bilinear coupling that makes alternating least
    squares zig-zag) are found in one step.  Y_j are the raw chain outputs: fitting their
    product keeps all 12 numbers of each near a rigid transform (Gram-Schmidt would leave
    the third rotation column and the column lengths free, and the gauge fix, which
    multiplies raw outputs by a rotation, would mix those into the model).  The
    step is halved until the cost falls (at most `halvings` times), else nothing changes;
    returns whether the model changed.
    """
    rows = np.ones(len(q)) if weights is None else np.asarray(weights, dtype=float)
    predicted, maps, bases = _chain_jacobians(decomp, q, chains)
    residual = flatten_poses(T) - flatten_poses(predicted)
    sizes = [12 * b.shape[1] for b in bases]
    offsets = np.cumsum([0] + sizes)
    g = np.concatenate([((H * rows[:, None]).T @ np.einsum('iko,ik->io', L, residual)).ravel()
                        for L, H in zip(maps, bases)])
    saved = [decomp.chains[j].weights.copy() for j in chains]
    if anchors is None:
        anchors = [w.reshape(-1, 12) for w in saved]
    # The pull towards the anchors enters the gradient at the current weights.
    offset = [saved[k].reshape(-1, 12) - anchors[k] for k in range(len(chains))]
    g -= np.concatenate([(ridge[k][:, None] * offset[k]).ravel() for k in range(len(chains))])
    with np.errstate(all='ignore'):
        try:
            step = _newton_step(maps, bases, rows, ridge, g, first_is_base=chains[0] == 0)
        except np.linalg.LinAlgError:
            return False
    if not np.all(np.isfinite(step)):
        return False
    start = float(np.sum(rows * np.sum(residual ** 2, axis=1))) + sum(
        float(np.sum(ridge[k][:, None] * offset[k] ** 2)) for k in range(len(chains)))
    scale = 1.0
    for _ in range(halvings + 1):
        penalty = 0.0
        for k, j in enumerate(chains):
            delta = scale * step[offsets[k]:offsets[k + 1]].reshape(-1, 12)
            penalty += float(np.sum(ridge[k][:, None] * (offset[k] + delta) ** 2))
            decomp.chains[j].weights = (saved[k].reshape(-1, 12) + delta).reshape(
                saved[k].shape)
        with np.errstate(all='ignore'):
            r = flatten_poses(T) - flatten_poses(compose(_raw_outputs(decomp, q)))
            cost = float(np.sum(rows * np.sum(r ** 2, axis=1))) + penalty
        if np.isfinite(cost) and cost < start:
            return True
        scale /= 2.0
    for j, W in zip(chains, saved):
        decomp.chains[j].weights = W
    return False


def _normal_block(La: np.ndarray, Ha: np.ndarray, Lb: np.ndarray, Hb: np.ndarray,
                  rows: np.ndarray) -> np.ndarray:
    """sum_i w_i (h_a h_b^T) kron (L_a^T L_b), (12 p_a, 12 p_b), as one product over samples."""
    pairs = ((Ha * rows[:, None])[:, :, None] * Hb[:, None, :]).reshape(len(rows), -1)
    maps_ab = (La.transpose(0, 2, 1) @ Lb).reshape(len(rows), 144)
    block = (pairs.T @ maps_ab).reshape(Ha.shape[1], Hb.shape[1], 12, 12)
    return block.transpose(0, 2, 1, 3).reshape(12 * Ha.shape[1], 12 * Hb.shape[1])


def _newton_step(maps, bases, rows: np.ndarray, ridge: Sequence[np.ndarray], g: np.ndarray,
                 first_is_base: bool) -> np.ndarray:
    """
    Solve (J^T W J + ridge) x = g for the learning chains' weights, the first one eliminated.

    The first learning chain's block is solved for first and its Schur complement leaves a
    small system for the others.  When that chain is the base chain (nothing before it in
    the product), a change of its output's row r moves only row r of the pose: its block
    is I_3 kron A with A (4p, 4p) = sum_i w_i (h h^T) kron (S S^T), S the product after it,
    so it is solved three times at a ninth of the size (paper5 PSOM: 500 instead of 1500
    unknowns), where a dense solve of all the chains' 12 sum p_j unknowns dominated the
    learner's CPU.  numpy's solver, not scipy's Cholesky: it releases the GIL, so a refit
    on a worker thread (core.background_refit) does not stall the learner's thread.
    Raises LinAlgError when a system is singular.
    """
    L0, H0 = maps[0], bases[0]
    p0 = H0.shape[1]
    pull0 = ridge[0]
    if first_is_base:
        # S[i, c', c] = dT[r, c] / dY[r, c'] for every row r (here r = 0).
        S = L0[:, :4, :4].transpose(0, 2, 1)
        SS = S @ S.transpose(0, 2, 1)
        # sum_i w_i h_a SS_cd h_b as one matrix product over the samples.
        Hw_SS = (H0 * rows[:, None])[:, :, None] * SS.reshape(len(rows), 1, 16)
        A = (Hw_SS.reshape(len(rows), 16 * p0).T @ H0).reshape(p0, 4, 4, p0)
        A = A.transpose(0, 1, 3, 2).reshape(4 * p0, 4 * p0)
        A[np.diag_indices_from(A)] += np.repeat(pull0, 4)

        def solve_first(V: np.ndarray) -> np.ndarray:
            # (p0, 3, 4, m) -> A's (p0, 4) layout, the three rows side by side.
            m = V.shape[1]
            V = V.reshape(p0, 3, 4, m).transpose(0, 2, 1, 3).reshape(4 * p0, 3 * m)
            X = np.linalg.solve(A, V)
            return X.reshape(p0, 4, 3, m).transpose(0, 2, 1, 3).reshape(12 * p0, m)
    else:
        G00 = _normal_block(L0, H0, L0, H0, rows)
        G00[np.diag_indices_from(G00)] += np.repeat(pull0, 12)

        def solve_first(V: np.ndarray) -> np.ndarray:
            return np.linalg.solve(G00, V)
    g0, g1 = g[:12 * p0, None], g[12 * p0:, None]
    if not len(g1):
        return solve_first(g0)[:, 0]
    G01 = np.concatenate([_normal_block(L0, H0, L, H, rows)
                          for L, H in zip(maps[1:], bases[1:])], axis=1)
    G11 = np.block([[_normal_block(La, Ha, Lb, Hb, rows) for Lb, Hb in zip(maps[1:], bases[1:])]
                    for La, Ha in zip(maps[1:], bases[1:])])
    G11[np.diag_indices_from(G11)] += np.concatenate([np.repeat(r, 12) for r in ridge[1:]])
    first = solve_first(np.concatenate([G01, g0], axis=1))     # one factorisation
    Z, x0 = first[:, :-1], first[:, -1:]
    x1 = np.linalg.solve(G11 - G01.T @ Z, g1 - Z.T @ g0)
    return np.concatenate([x0 - Z @ x1, x1])[:, 0]
