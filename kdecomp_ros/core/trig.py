"""
Exact learner of a revolute chain: tensor products of (1, cos q, sin q), one per joint.

Every entry of the 4x4 pose of a serial chain of revolute joints is affine in
(1, cos q_i, sin q_i) for each joint separately, whatever the DH parameters, the tool, the
encoder offsets or any constant rigid transform inserted between the links (the idea
behind Kinematic Bezier Maps, Ulbrich et al.).  So the 12 learned pose numbers of a k-joint
chain are linear in the 3^k tensor-product features, and a linear least-squares fit on any
input set whose design matrix has full rank (e.g. a grid of 3 nodes per joint) represents
the chain exactly.  Outputs of an exact fit are already rigid, so the Gram-Schmidt step of
the decomposition leaves them as they are.

Basis.  Per joint the span of (1, cos q, sin q) is used through the equivalent basis
(1, cos(q - c), sin(q - c)) around the range centre c, orthonormalised for the uniform
distribution on [lower, upper]: the tensor-product features are then orthonormal for
uniform random configurations, which keeps the least-squares and RLS problems well
conditioned (with raw cos/sin on [-45, 45] deg, 1 and cos q are nearly collinear).

Offline fit.  Ridge regression, W = argmin ||Phi W - Y||^2 + lam ||W||^2.  `ridge=None`
(the default) picks lam by generalised cross-validation (GCV) over a log grid of
lam / (mean eigenvalue of Phi^T Phi) in [1e-12, 1e2]: with noise-free data GCV picks the
smallest value (the fit stays exact up to rounding), with noisy data it shrinks the poorly
excited directions.  When fewer than 2 p samples are given (p = 3^k features, too few
residual degrees of freedom for GCV) the smallest value is used.  A float `ridge` fixes lam
as that multiple of the mean eigenvalue.

Joint refinement (`refine_jointly`).  The per-chain fits learn the rotation of N1 only from
the observed orientations of chain 1's sweep, and that rotation error is multiplied by the
lever arm of the later chains.  When the later chains' sweeps move the leading joints too
(fit_offline's rest_sampler), every pose p = p1(q1) + R1(q1) p2(q2) also carries R1 through
the much more precise positions.  So after the per-chain fits all chains are refitted
together to every observed pose by alternating least squares: with the other chains fixed
(orthonormalised), N1(q1) ... Nd(qd) is linear in chain j's weights, and with a rigid prefix
P the residual T - P Nj S has the norm of P^-1 T - Nj S, whose three rows decouple into
three least-squares problems sharing one normal matrix (4 p unknowns each).  Positions and
rotation entries are weighted by the inverse of their residual variances, estimated afresh
on every pass, so no noise level has to be given (paper8, 1 mm / 0.5 deg noise, 1921
samples: 0.62 mm instead of 1.22 mm, docs/LEARNERS.md).

Online updates: recursive least squares with exponential forgetting, in information form
with regularised forgetting:

    R_t = f R_{t-1} + (1 - f) r0 I + phi phi^T,     W_t = W_{t-1} + rate R_t^-1 phi e^T,

e = target - W^T phi the error at the presented input.  R_t >= r0 I whenever R_0 >= r0 I
(by induction), and R_t <= R_0 + (r0 + max|phi|^2 / (1 - f)) I, so the covariance
P = R^-1 stays symmetric positive definite and bounded above and below however poor the
excitation is: no covariance wind-up.  R is symmetrised after every update and the gain is
computed through a Cholesky factorisation of R.  After an offline fit R_0 = Phi^T Phi + lam I
(the offline data count as information until forgotten).

The `rate` of Algorithm 3 scales the RLS correction.  The RLS step alone moves the output at
the presented input by the fraction g = phi^T R_t^-1 phi < 1 of the error (R_t contains
phi phi^T), so the scaled step moves it by rate * g < rate: with Algorithm 3's rates (1/d
each in concurrent mode) the corrections of all chains together cancel less than the whole
error and never revert its sign, as Section IV-2 asks; rate 1 (N2-only, N1-only) is plain
RLS.  Scaling the information update instead (a sample weight) would not keep that bound.

Forgetting factor default: f = 1 - 1 / (3 p), a memory of about three samples per feature
(0.963 for p = 9, 0.988 for p = 27, 0.9959 for p = 81).  On paper5 after +10 deg encoders
(concurrent) a memory of 10 p left 5 mm after 1000 samples, 3 p leaves 0.3 mm and 1 p
0.003 mm; the shorter the memory, the noisier the estimate with noisy poses, and 3 p still
averages each unknown over a few samples.  The offline data count as R_0 until forgotten.
"""

import math
from typing import Optional, Sequence

import numpy as np
from scipy.linalg import cho_factor, cho_solve, LinAlgError

from .decomposition import compose, Decomposition
from .grid import (apply_per_axis, axis_nodes, grid_points, partial_bases, tensor_jet_one,
                   tensor_rows, tensor_value_one)
from .learner import flatten_poses, unflatten_poses
from .se3 import gram_schmidt, invert

__all__ = ['TrigLearner', 'default_forgetting', 'refine_jointly', 'trig_basis']

# Candidate ridge strengths for GCV, relative to the mean eigenvalue of Phi^T Phi.
_RIDGE_GRID = np.logspace(-12, 2, 29)
# Prior information r0 of the regularised forgetting, relative to one unit-norm sample.
_PRIOR_INFORMATION = 1e-3
# Quadrature nodes for the per-joint orthonormalisation.
_QUADRATURE = 64
# Joint refinement: passes over all chains, and the relative decrease of the weighted
# residual below which it stops (ALS converges in about 5 passes on paper8).
_REFINE_PASSES = 20
_REFINE_TOLERANCE = 1e-6


def default_forgetting(features: int) -> float:
    """Forgetting factor for `features` unknowns: a memory of about 3 samples per feature."""
    return 1.0 - 1.0 / (3.0 * features)


def _raw_basis(x: np.ndarray, centre: float):
    u = x - centre
    return np.stack([np.ones_like(u), np.cos(u), np.sin(u)], axis=-1)


def _raw_basis_derivative(x: np.ndarray, centre: float):
    u = x - centre
    return np.stack([np.zeros_like(u), -np.sin(u), np.cos(u)], axis=-1)


def _orthonormaliser(lower: float, upper: float) -> np.ndarray:
    """Return A (3, 3) making A @ raw(q) orthonormal for the uniform measure on the range."""
    centre = (lower + upper) / 2.0
    x, w = np.polynomial.legendre.leggauss(_QUADRATURE)
    q = centre + (upper - lower) / 2.0 * x
    B = _raw_basis(q, centre)
    gram = (B * (w / 2.0)[:, None]).T @ B
    L = np.linalg.cholesky(gram)
    return np.linalg.inv(L)


def trig_basis(lower: float, upper: float, q: np.ndarray, derivative: bool = False):
    """Return the orthonormalised per-joint basis (N, 3) at q, or its derivative in q."""
    A = _orthonormaliser(lower, upper)
    centre = (lower + upper) / 2.0
    raw = _raw_basis_derivative(q, centre) if derivative else _raw_basis(q, centre)
    return raw @ A.T


class TrigLearner:
    """Linear model on the 3^k tensor-product (1, cos, sin) features of one chain."""

    kind = 'trig'
    supports_online = True

    def __init__(self, lower: Sequence[float], upper: Sequence[float], grid: Sequence[int],
                 spacing: str = 'chebyshev', ridge: Optional[float] = None,
                 forgetting: Optional[float] = None):
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.grid = tuple(int(g) for g in grid)
        if not (len(self.lower) == len(self.upper) == len(self.grid)):
            raise ValueError('lower, upper and grid need one entry per joint')
        if any(g < 3 for g in self.grid):
            raise ValueError(f'the trig learner needs at least 3 nodes per joint, got '
                             f'{list(self.grid)}')
        if ridge is not None and not (np.isfinite(ridge) and ridge >= 0):
            raise ValueError(f'ridge must be a finite number >= 0, got {ridge}')
        self.spacing = spacing
        self.ridge = ridge
        self.features = 3 ** len(self.grid)
        if forgetting is None:
            forgetting = default_forgetting(self.features)
        if not 0.0 < forgetting <= 1.0:
            raise ValueError(f'forgetting factor must be in (0, 1], got {forgetting}')
        self.forgetting = float(forgetting)
        self.centres = (self.lower + self.upper) / 2.0
        self.transforms = [_orthonormaliser(lo, hi) for lo, hi in zip(self.lower, self.upper)]
        # The same, as Python floats for `output_one`: (centre, A's rows) per joint.
        self._joint_floats = [(float(c), A.tolist()) for c, A in zip(self.centres,
                                                                     self.transforms)]
        self.nodes = axis_nodes(self.lower, self.upper, self.grid, spacing)
        for j, nodes in enumerate(self.nodes):
            if np.linalg.matrix_rank(self._joint_basis(j, nodes), tol=1e-9) < 3:
                raise ValueError(f'trig learner: the {len(nodes)} grid nodes of joint {j} do '
                                 f'not give 3 independent (1, cos, sin) values')
        # Identity output until trained: the constant feature is 1 / A[0, 0] times basis 0.
        self.weights = np.zeros((self.features, 12))
        self.weights[0, [0, 5, 10]] = 1.0 / np.prod([A[0, 0] for A in self.transforms])
        self.information = np.eye(self.features)
        self.ridge_used = 0.0

    @property
    def n_inputs(self) -> int:
        """Return the number of joints of the chain."""
        return len(self.grid)

    @property
    def prior_information(self) -> float:
        """Return r0 of the regularised forgetting (the floor of the information matrix)."""
        return _PRIOR_INFORMATION

    # -- features -------------------------------------------------------------------------
    def _joint_basis(self, j: int, x: np.ndarray, derivative: bool = False) -> np.ndarray:
        raw = (_raw_basis_derivative if derivative else _raw_basis)(x, self.centres[j])
        return raw @ self.transforms[j].T

    def _features(self, q: np.ndarray) -> np.ndarray:
        """Tensor-product features (N, 3^k), joint 0 the slowest index (C order)."""
        return tensor_rows([self._joint_basis(j, q[:, j]) for j in range(self.n_inputs)])

    def basis(self, q: np.ndarray) -> np.ndarray:
        """Return the features phi (3^k,) at one input q (k,): the raw output is phi @ weights."""
        return self._features(np.asarray(q, dtype=float).reshape(1, -1))[0]

    def design(self, q: np.ndarray) -> np.ndarray:
        """Return the features Phi (N, 3^k) at inputs q (N, k) at once: raw outputs Phi @ W."""
        return self._features(np.atleast_2d(np.asarray(q, dtype=float)))

    def training_inputs(self) -> np.ndarray:
        """Return the grid nodes (3 or more per joint), (prod(grid), k): a full-rank design."""
        return grid_points(self.nodes)

    # -- offline ----------------------------------------------------------------------------
    def fit(self, q: np.ndarray, T: np.ndarray) -> None:
        """Ridge least squares on any inputs (M, k); the strength by GCV unless fixed."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        Y = flatten_poses(np.asarray(T, dtype=float))
        Phi = self._features(q)
        m, p = Phi.shape
        U, s, Vt = np.linalg.svd(Phi, full_matrices=False)
        scale = float(np.sum(s ** 2)) / p
        UtY = U.T @ Y
        if self.ridge is not None:
            candidates = [self.ridge]
        elif m < 2 * p:
            candidates = [_RIDGE_GRID[0]]
        else:
            candidates = _RIDGE_GRID
        best = None
        for rel in candidates:
            lam = rel * scale
            shrink = s / (s ** 2 + lam)
            W = Vt.T @ (shrink[:, None] * UtY)
            if len(candidates) == 1:
                best = (0.0, lam, W)
                break
            resid = Y - Phi @ W
            dof = m - float(np.sum(s ** 2 / (s ** 2 + lam)))
            gcv = m * float(np.sum(resid ** 2)) / max(dof, 1e-12) ** 2
            if best is None or gcv < best[0] * (1 - 1e-9):
                best = (gcv, lam, W)
        _, lam, W = best
        if np.sum(s > s[0] * 1e-10) < p and lam < 1e-9 * scale:
            raise ValueError(f'trig fit: the {m} inputs do not determine the {p} features; '
                             f'use at least 3 distinct values per joint or set a ridge')
        self.weights = W
        self.ridge_used = lam
        self.information = (Vt.T * (s ** 2 + lam)) @ Vt
        self.information = (self.information + self.information.T) / 2.0
        floor = self.prior_information
        self.information += max(0.0, floor - lam) * np.eye(p)

    def refit(self, q: np.ndarray, Y: np.ndarray, suffix: np.ndarray,
              weights: np.ndarray) -> None:
        """
        Weighted least squares for the top rows of N(q) S ~ Y, N this chain (one ALS step).

        q (M, k) inputs, Y (M, 4, 4) targets (the observed pose with the rigid chains before
        this one removed), suffix S (M, 4, 4) the product of the chains after it, weights (4,)
        per column (three rotation columns, then the position).  Row c of the model is
        phi^T W_c S with W_c (p, 4), so the three rows share one normal matrix.
        """
        phi = self._features(np.atleast_2d(np.asarray(q, dtype=float)))
        m, p = phi.shape
        root = np.sqrt(np.asarray(weights, dtype=float))
        # Z[(f, e), (i, b)] = phi_i[f] S_i[e, b] sqrt(w_b): the design, transposed.
        Z = (phi[:, :, None, None] * (suffix * root)[:, None, :, :]).reshape(m, 4 * p, 4)
        Z = np.transpose(Z, (1, 0, 2)).reshape(4 * p, 4 * m)
        targets = (Y[:, :3, :] * root).transpose(0, 2, 1).reshape(4 * m, 3)
        try:
            factor = cho_factor(Z @ Z.T, lower=True, check_finite=False)
        except LinAlgError:
            raise ValueError('trig joint refinement: the observed configurations do not '
                             'determine the chain weights') from None
        W = cho_solve(factor, Z @ targets, check_finite=False).reshape(p, 4, 3)
        self.weights = np.transpose(W, (0, 2, 1)).reshape(p, 12)
        self.information = phi.T @ phi
        self.information[np.diag_indices(p)] += max(self.ridge_used, self.prior_information)

    # -- queries ----------------------------------------------------------------------------
    def predict(self, q: np.ndarray) -> np.ndarray:
        """Raw outputs (N, 4, 4) at inputs (N, k)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if len(q) == 1:
            return unflatten_poses(np.array([self.output_one(q[0])]))
        return unflatten_poses(self._features(q) @ self.weights)

    def output_one(self, q: np.ndarray) -> list:
        """Return the raw output at one input q (k,) as its top 3x4 rows, 12 floats."""
        return tensor_value_one(self.weights, self._bases_one(q)[0])

    def jet_one(self, q: np.ndarray) -> tuple:
        """Return `output_one` and the k partials of the raw output there (12 floats each)."""
        return tensor_jet_one(self.weights, *self._bases_one(q))

    def _bases_one(self, q: np.ndarray) -> tuple:
        """
        Return the per-joint bases and their derivatives at one input, in Python floats.

        A joint state's answer: `_joint_basis`'s NumPy calls on arrays of 3 cost 5x more.
        """
        bases, derivatives = [], []
        for x, (centre, rows) in zip(q.tolist(), self._joint_floats):
            c, s = math.cos(x - centre), math.sin(x - centre)
            bases.append([a0 + a1 * c + a2 * s for a0, a1, a2 in rows])
            derivatives.append([a2 * c - a1 * s for _, a1, a2 in rows])
        return bases, derivatives

    def derivative(self, q: np.ndarray) -> np.ndarray:
        """Analytic partial derivatives of the raw output, (N, k, 4, 4)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        k = self.n_inputs
        rows = partial_bases([self._joint_basis(j, q[:, j]) for j in range(k)],
                             [self._joint_basis(j, q[:, j], derivative=True) for j in range(k)])
        out = np.zeros((len(q), k, 4, 4))
        out[:, :, :3, :] = (tensor_rows(rows) @ self.weights).reshape(len(q), k, 3, 4)
        return out

    def shifted_weights(self, delta: np.ndarray,
                        weights: Optional[np.ndarray] = None) -> np.ndarray:
        """
        Return the weights (3^k, 12 m) of the map q -> N(q + delta): an encoder offset.

        `weights` (3^k, 12 m): those of m other maps of this chain's basis, side by side
        (default its own).

        Exact: (1, cos(u + d), sin(u + d)) = (1, cos u, sin u) R(d), so each joint's
        orthonormalised features map by A^-T R(d) A^T.
        """
        matrices = []
        for A, d in zip(self.transforms, delta):
            c, s = np.cos(d), np.sin(d)
            R = np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])
            # Features b = raw A^T; b(u + d) = raw(u) R A^T = b(u) A^-T R A^T; the weights
            # then map by the transpose's action: W' = (A^-T R A^T) W along the axis.
            matrices.append(np.linalg.solve(A.T, R @ A.T))
        return apply_per_axis(self.weights if weights is None else weights,
                              (3,) * self.n_inputs, matrices)

    # -- online -----------------------------------------------------------------------------
    def learn(self, q: np.ndarray, T: np.ndarray, rate: float) -> None:
        """One RLS step with regularised forgetting; the correction is scaled by `rate`."""
        q = np.asarray(q, dtype=float).reshape(1, -1)
        phi = self._features(q)[0]
        error = flatten_poses(np.asarray(T, dtype=float)) - phi @ self.weights
        f = self.forgetting
        R = f * self.information
        R[np.diag_indices_from(R)] += (1.0 - f) * self.prior_information
        R += np.outer(phi, phi)
        R = (R + R.T) / 2.0
        self.information = R
        gain = cho_solve(cho_factor(R, lower=True, check_finite=False), phi,
                         check_finite=False)
        self.weights += np.outer(rate * gain, error)

    def covariance(self) -> np.ndarray:
        """Return the RLS covariance P = R^-1 (for checks and diagnostics)."""
        return np.linalg.inv(self.information)

    # -- model files ------------------------------------------------------------------------
    def to_arrays(self) -> dict:
        """Return grid, spacing, ranges, weights, RLS state and settings (ridge -1: GCV)."""
        return {'grid': np.array(self.grid), 'spacing': np.array(self.spacing),
                'lower': self.lower, 'upper': self.upper, 'weights': self.weights,
                'information': self.information, 'forgetting': np.array(self.forgetting),
                'ridge': np.array(-1.0 if self.ridge is None else self.ridge),
                'ridge_used': np.array(self.ridge_used)}

    @classmethod
    def from_arrays(cls, arrays: dict) -> 'TrigLearner':
        """Rebuild from `to_arrays` output; shapes are checked."""
        ridge = float(arrays['ridge']) if 'ridge' in arrays else -1.0
        learner = cls(arrays['lower'], arrays['upper'], [int(g) for g in arrays['grid']],
                      str(arrays['spacing']), ridge=None if ridge < 0 else ridge,
                      forgetting=float(arrays['forgetting']))
        weights = np.asarray(arrays['weights'], dtype=float)
        info = np.asarray(arrays['information'], dtype=float)
        p = learner.features
        if weights.shape != (p, 12) or info.shape != (p, p):
            raise ValueError(f'trig arrays have shapes {weights.shape}, {info.shape}; '
                             f'expected ({p}, 12), ({p}, {p})')
        learner.weights = weights.copy()
        learner.information = info.copy()
        learner.ridge_used = float(arrays.get('ridge_used', 0.0))
        return learner


def refine_jointly(decomp: Decomposition, q: np.ndarray, T: np.ndarray,
                   max_passes: int = _REFINE_PASSES,
                   tolerance: float = _REFINE_TOLERANCE) -> int:
    """
    Refit all trig chains together to every observed pose (alternating least squares).

    q (M, n) and T (M, 4, 4) are all the observed configurations and poses (the sweeps of
    fit_offline and any others).  Each pass refits chain 1, ..., chain d in turn with the
    others fixed, weighting positions and rotation entries by the inverse of their residual
    variances; it stops when a pass lowers the weighted residual by less than `tolerance`
    (relative) or after `max_passes`.  Returns the number of passes.
    """
    if not all(isinstance(c, TrigLearner) for c in decomp.chains):
        raise ValueError('joint refinement needs trig learners for every chain')
    q = np.atleast_2d(np.asarray(q, dtype=float))
    T = np.asarray(T, dtype=float)
    if q.shape != (len(T), decomp.n_joints) or T.shape[1:] != (4, 4):
        raise ValueError(f'joint refinement needs q (M, {decomp.n_joints}) and T (M, 4, 4), '
                         f'got {q.shape} and {T.shape}')
    eye = np.broadcast_to(np.eye(4), (len(q), 4, 4))
    for passes in range(1, max_passes + 1):
        outputs = decomp.chain_outputs(q)
        residual = T - compose(outputs)
        # Floors keep the weights finite when the fit is already exact (noise-free data).
        tiny = np.finfo(float).tiny
        weights = 1.0 / np.maximum([np.mean(residual[:, :3, :3] ** 2)] * 3
                                   + [np.mean(residual[:, :3, 3] ** 2)], tiny)
        before = _weighted_cost(residual, weights)
        for j, chain in enumerate(decomp.chains):
            prefix = compose([eye] + outputs[:j])
            suffix = compose([eye] + outputs[j + 1:])
            chain.refit(q[:, decomp.slices[j]], invert(prefix) @ T, suffix, weights)
            outputs[j] = gram_schmidt(chain.predict(q[:, decomp.slices[j]]))
        after = _weighted_cost(T - compose(outputs), weights)
        if before - after <= tolerance * before:
            break
    return passes


def _weighted_cost(residual: np.ndarray, weights: np.ndarray) -> float:
    return float(np.sum(residual[:, :3, :] ** 2 * weights))
