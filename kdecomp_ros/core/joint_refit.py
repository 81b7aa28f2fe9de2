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

from typing import Any, Callable, Generator, Optional, Sequence, Tuple

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from .decomposition import compose, Decomposition
from .learner import flatten_poses
from .se3 import invert

__all__ = ['advance', 'gauss_newton_refit', 'gauss_newton_steps', 'refit_chains',
           'refit_chains_steps', 'run_steps', 'Steps']

# A refit cut into steps: a generator that yields between them and returns the result.
Steps = Generator[None, None, Any]
# Sliced refits: samples per partial sum, right-hand sides per partial solve (each a few ms
# for paper5 PSOM, whose whole refit takes ~100 ms on one BLAS thread).
_SLICE_ROWS = 64
_SLICE_COLUMNS = 64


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
    return run_steps(refit_chains_steps(decomp, q, T, chains, ridge, passes, anchors, weights))


def refit_chains_steps(decomp: Decomposition, q: np.ndarray, T: np.ndarray,
                       chains: Sequence[int], ridge: Sequence[np.ndarray], passes: int = 1,
                       anchors: Optional[Sequence[np.ndarray]] = None,
                       weights: Optional[np.ndarray] = None, sliced: bool = False) -> Steps:
    """`refit_chains` as steps (`gauss_newton_steps`); sliced: one chain's solve per step."""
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
            _add_pull(A, pull, 1)
            try:
                W_new = np.linalg.solve(A, Hw.T @ targets + _pulled(pull, anchor))
            except np.linalg.LinAlgError:
                W_new = np.full(anchor.shape, np.nan)
            if not np.all(np.isfinite(W_new)):
                for k, before in zip(chains, saved):
                    decomp.chains[k].weights = before
                return False
            chain.weights = W_new.reshape(chain.weights.shape)
            if sliced:
                yield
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
    return run_steps(gauss_newton_steps(decomp, q, T, chains, ridge, anchors, weights,
                                        halvings))


def gauss_newton_steps(decomp: Decomposition, q: np.ndarray, T: np.ndarray,
                       chains: Sequence[int], ridge: Sequence[np.ndarray],
                       anchors: Optional[Sequence[np.ndarray]] = None,
                       weights: Optional[np.ndarray] = None, halvings: int = 4,
                       sliced: bool = False) -> Steps:
    """
    `gauss_newton_refit` as steps: a generator whose value (StopIteration) is its result.

    `sliced` cuts the work into slices of a few ms each (sums over `_SLICE_ROWS` samples,
    solves by Cholesky over `_SLICE_COLUMNS` right-hand sides), for a caller that runs one
    slice per learned sample; the solution is the same up to rounding.  Whole (False),
    it yields never and computes exactly what the refit always did.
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
    g -= np.concatenate([_pulled(ridge[k], offset[k]).ravel() for k in range(len(chains))])
    if sliced:
        yield
    try:
        step = yield from _newton_step(maps, bases, rows, ridge, g, chains[0] == 0, sliced)
    except np.linalg.LinAlgError:
        return False
    if not np.all(np.isfinite(step)):
        return False
    start = float(np.sum(rows * np.sum(residual ** 2, axis=1))) + sum(
        float(np.sum(offset[k] * _pulled(ridge[k], offset[k]))) for k in range(len(chains)))
    scale = 1.0
    for _ in range(halvings + 1):
        if sliced:
            yield
        penalty = 0.0
        for k, j in enumerate(chains):
            delta = scale * step[offsets[k]:offsets[k + 1]].reshape(-1, 12)
            moved = offset[k] + delta
            penalty += float(np.sum(moved * _pulled(ridge[k], moved)))
            decomp.chains[j].weights = (saved[k].reshape(-1, 12) + delta).reshape(
                saved[k].shape)
        r = flatten_poses(T) - flatten_poses(compose(_raw_outputs(decomp, q)))
        cost = float(np.sum(rows * np.sum(r ** 2, axis=1))) + penalty
        if np.isfinite(cost) and cost < start:
            return True
        scale /= 2.0
    for j, W in zip(chains, saved):
        decomp.chains[j].weights = W
    return False


def advance(steps: Steps) -> Tuple[bool, Any]:
    """
    Run one step of `steps`; return (True, its result) when it has ended, else (False, None).

    The steps overflow silently: a refit's result is checked for finiteness, and a
    non-finite one leaves the model as it was.
    """
    with np.errstate(all='ignore'):
        try:
            next(steps)
        except StopIteration as end:
            return True, end.value
    return False, None


def run_steps(steps: Steps) -> Any:
    """Run `steps` to the end; return their result."""
    while True:
        done, result = advance(steps)
        if done:
            return result


def _pulled(pull: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Return the pull (a diagonal (p,) or a matrix (p, p)) applied to X (p, m)."""
    return pull[:, None] * X if pull.ndim == 1 else pull @ X


def _add_pull(M: np.ndarray, pull: np.ndarray, outputs: int) -> None:
    """Add pull kron I_outputs to M in place (M's rows: a weight's outputs side by side)."""
    if pull.ndim == 1:
        M[np.diag_indices_from(M)] += np.repeat(pull, outputs)
    else:
        M += np.kron(pull, np.eye(outputs))


def _normal_block(La: np.ndarray, Ha: np.ndarray, Lb: np.ndarray, Hb: np.ndarray,
                  rows: np.ndarray) -> np.ndarray:
    """sum_i w_i (h_a h_b^T) kron (L_a^T L_b), (12 p_a, 12 p_b), as one product over samples."""
    pairs = ((Ha * rows[:, None])[:, :, None] * Hb[:, None, :]).reshape(len(rows), -1)
    maps_ab = (La.transpose(0, 2, 1) @ Lb).reshape(len(rows), 144)
    block = (pairs.T @ maps_ab).reshape(Ha.shape[1], Hb.shape[1], 12, 12)
    return block.transpose(0, 2, 1, 3).reshape(12 * Ha.shape[1], 12 * Hb.shape[1])


def _summed(term: Callable[[slice], np.ndarray], n: int, sliced: bool,
            per_step: int = _SLICE_ROWS) -> Steps:
    """Return the sum over slices s of term(s), `per_step` rows a step when `sliced`."""
    size = per_step if sliced else max(n, 1)
    total = None
    for lo in range(0, n, size):
        part = term(slice(lo, lo + size))
        total = part if total is None else total + part
        if sliced:
            yield
    return total


def _solved(M: np.ndarray, V: np.ndarray, sliced: bool) -> Steps:
    """
    Return M^-1 V; when `sliced`, Cholesky first, then a slice of V's columns per step.

    Whole, numpy's LU solve, as the refit has always done (the in-place reference the
    sliced refits are checked against).  Raises LinAlgError when M is singular (sliced:
    not positive definite).
    """
    if not sliced:
        return np.linalg.solve(M, V)
    factor = cho_factor(M)
    yield
    X = np.empty(V.shape)
    for lo in range(0, V.shape[1], _SLICE_COLUMNS):
        X[:, lo:lo + _SLICE_COLUMNS] = cho_solve(factor, V[:, lo:lo + _SLICE_COLUMNS])
        yield
    return X


def _newton_step(maps, bases, rows: np.ndarray, ridge: Sequence[np.ndarray], g: np.ndarray,
                 first_is_base: bool, sliced: bool) -> Steps:
    """
    Solve (J^T W J + ridge) x = g for the learning chains' weights, the first one eliminated.

    The first learning chain's block is solved for first and its Schur complement leaves a
    small system for the others.  When that chain is the base chain (nothing before it in
    the product), a change of its output's row r moves only row r of the pose: its block
    is I_3 kron A with A (4p, 4p) = sum_i w_i (h h^T) kron (S S^T), S the product after it,
    so it is solved three times at a ninth of the size (paper5 PSOM: 500 instead of 1500
    unknowns), where a dense solve of all the chains' 12 sum p_j unknowns dominated the
    learner's CPU.  Raises LinAlgError when a system is singular.
    """
    L0, H0 = maps[0], bases[0]
    p0 = H0.shape[1]
    pull0 = ridge[0]
    n = len(rows)
    if first_is_base:
        # S[i, c', c] = dT[r, c] / dY[r, c'] for every row r (here r = 0).
        S = L0[:, :4, :4].transpose(0, 2, 1)
        SS = S @ S.transpose(0, 2, 1)

        def base_block(s: slice) -> np.ndarray:
            # sum_i w_i h_a SS_cd h_b as one matrix product over the samples.
            Hw_SS = (H0[s] * rows[s, None])[:, :, None] * SS[s].reshape(-1, 1, 16)
            return Hw_SS.reshape(-1, 16 * p0).T @ H0[s]
        A = (yield from _summed(base_block, n, sliced)).reshape(p0, 4, 4, p0)
        A = A.transpose(0, 1, 3, 2).reshape(4 * p0, 4 * p0)
        _add_pull(A, pull0, 4)

        def solve_first(V: np.ndarray) -> Steps:
            # (p0, 3, 4, m) -> A's (p0, 4) layout, the three rows side by side.
            m = V.shape[1]
            V = V.reshape(p0, 3, 4, m).transpose(0, 2, 1, 3).reshape(4 * p0, 3 * m)
            X = yield from _solved(A, V, sliced)
            return X.reshape(p0, 4, 3, m).transpose(0, 2, 1, 3).reshape(12 * p0, m)
    else:
        G00 = yield from _summed(lambda s: _normal_block(L0[s], H0[s], L0[s], H0[s], rows[s]),
                                 n, sliced)
        _add_pull(G00, pull0, 12)

        def solve_first(V: np.ndarray) -> Steps:
            return (yield from _solved(G00, V, sliced))
    g0, g1 = g[:12 * p0, None], g[12 * p0:, None]
    if not len(g1):
        return (yield from solve_first(g0))[:, 0]

    def block(La, Ha, Lb, Hb) -> Steps:
        return (yield from _summed(lambda s: _normal_block(La[s], Ha[s], Lb[s], Hb[s],
                                                           rows[s]), n, sliced))
    others = list(zip(maps[1:], bases[1:]))
    G01 = []
    G11 = [[] for _ in others]
    for a, (La, Ha) in enumerate(others):
        G01.append((yield from block(L0, H0, La, Ha)))
        for Lb, Hb in others:
            G11[a].append((yield from block(La, Ha, Lb, Hb)))
    G01, G11 = np.concatenate(G01, axis=1), np.block(G11)
    lo = 0
    for pull in ridge[1:]:
        hi = lo + 12 * len(pull)
        _add_pull(G11[lo:hi, lo:hi], pull, 12)
        lo = hi
    first = yield from solve_first(np.concatenate([G01, g0], axis=1))   # one factorisation
    Z, x0 = first[:, :-1], first[:, -1:]
    schur = G11 - (yield from _summed(lambda s: G01[s].T @ Z[s], len(Z), sliced,
                                      4 * _SLICE_ROWS))
    x1 = yield from _solved(schur, g1 - Z.T @ g0, sliced)
    return np.concatenate([x0 - Z @ x1, x1])[:, 0]
