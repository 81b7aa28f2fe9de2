"""
Parameterized Self-Organizing Map: tensor-product Lagrange interpolation on a grid.

Each neuron sits at a node of a rectangular grid in joint space and stores the 12 pose
numbers observed there.  The map's output is the Lagrange interpolant through all nodes.
For online use the neuron weights are adapted by normalised least mean squares (the
Widrow-Hoff rule of eq. 17), written in the normalised form in which learning rate 1 makes
the output at the presented input equal the presented sample.
"""

import functools
from typing import Optional, Sequence

import numpy as np
from numpy.polynomial import polynomial as poly

from .grid import (apply_per_axis, axis_nodes, grid_points, partial_bases, tensor_jet_one,
                   tensor_rows, tensor_value_one)
from .learner import flatten_poses, unflatten_poses

__all__ = ['coarse_chains', 'PSOM', 'REVOLUTE_TOLERANCE', 'lagrange_basis']

# Elements allowed in one intermediate array during batch evaluation (8 bytes each).
_BATCH_ELEMENTS = 1 << 23
# Nodes that interpolate a revolute joint's (cos, sin) worse than this (of 1) on its range
# cannot hold a revolute chain's map, nor a change of it, between them.
REVOLUTE_TOLERANCE = 0.01


@functools.lru_cache(maxsize=None)
def _eye(m: int) -> np.ndarray:
    eye = np.eye(m)
    eye.setflags(write=False)
    return eye


def _inverse_differences(nodes: np.ndarray) -> np.ndarray:
    """1 / (x_a - x_c) for a != c, 0 on the diagonal: shape (m, m)."""
    denom = nodes[:, None] - nodes[None, :]
    np.fill_diagonal(denom, np.inf)
    return 1.0 / denom


def lagrange_basis(nodes: np.ndarray, x: np.ndarray, inv_diff: np.ndarray = None) -> np.ndarray:
    """
    Lagrange basis polynomials of `nodes` at points x: shape (N, m).

    L_a(x) = prod_{c != a} (x - x_c) / (x_a - x_c); `inv_diff` may be passed precomputed.
    """
    if inv_diff is None:
        inv_diff = _inverse_differences(nodes)
    ratio = (x[:, None, None] - nodes[None, None, :]) * inv_diff[None]
    # The diagonal of inv_diff is 0, so adding the identity makes each c = a factor 1.
    return (ratio + _eye(len(nodes))).prod(axis=2)


def _product_derivative(ratio: np.ndarray, inv_diff: np.ndarray) -> np.ndarray:
    """
    Return d/dx of prod_c ratio[..., a, c], whose factor c has the slope inv_diff[a, c].

    The product rule as sum_b slope_b * (the factors before b) * (those after b): prefix
    and suffix products, so no division by a factor that is 0 at a node.
    """
    ones = np.ones(ratio.shape[:-1] + (1,))
    prefix = np.concatenate([ones, np.cumprod(ratio[..., :-1], axis=-1)], axis=-1)
    suffix = np.concatenate([np.cumprod(ratio[..., :0:-1], axis=-1)[..., ::-1], ones], axis=-1)
    return (prefix * suffix * inv_diff).sum(axis=-1)


def _axis_grams(nodes: np.ndarray, lower: float, upper: float) -> tuple:
    """
    Return the mean of L_a L_b and of L_a'' L_b'' over [lower, upper], each (m, m).

    L_a are the Lagrange polynomials of `nodes` (degree m - 1), written in the monomials of
    s = (x - mid) / half on [-1, 1], where m Gauss-Legendre points integrate them exactly.
    """
    m = len(nodes)
    mid, half = (lower + upper) / 2.0, (upper - lower) / 2.0
    coefficients = np.linalg.inv(poly.polyvander((nodes - mid) / half, m - 1))
    s, w = np.polynomial.legendre.leggauss(m)
    w = w / 2.0
    L = poly.polyvander(s, m - 1) @ coefficients
    mass = L.T @ (w[:, None] * L)
    if m < 3:
        return mass, np.zeros((m, m))
    L2 = poly.polyvander(s, m - 3) @ poly.polyder(coefficients, 2, axis=0) / half ** 2
    return mass, L2.T @ (w[:, None] * L2)


def _stack_axes(nodes: list, inv_diff: list) -> tuple:
    """
    Pad the axes of a grid to one (k, m) node table, m = the largest axis.

    Returns (nodes, inverse differences (k, m, m), unit (k, m, m), mask (k, m), shift (k, m),
    weights (k, m)) for the two evaluations below.  In the product form `unit` is 1 on the
    diagonal and in every padded row or column and the padded inverse differences are 0;
    in the prefix form x * mask + shift is x - node, and exactly 1 where padded; weights are
    the barycentric 1 / prod_{c != a} (x_a - x_c).  So padding never changes a real value.
    """
    k, m = len(nodes), max(len(n) for n in nodes)
    table, inv, unit = np.zeros((k, m)), np.zeros((k, m, m)), np.ones((k, m, m))
    mask, weights = np.zeros((k, m)), np.zeros((k, m))
    for j, (axis, axis_inv) in enumerate(zip(nodes, inv_diff)):
        g = len(axis)
        table[j, :g] = axis
        inv[j, :g, :g] = axis_inv
        unit[j, :g, :g] = np.eye(g)
        mask[j, :g] = 1.0
        differences = axis[:, None] - axis[None, :] + np.eye(g)
        weights[j, :g] = 1.0 / differences.prod(axis=1)
    shift = (1.0 - mask) - table * mask
    arrays = (table, inv, unit, mask, shift, weights)
    for array in arrays:
        array.setflags(write=False)
    return arrays


def _basis_table(x: np.ndarray, stacked: tuple) -> np.ndarray:
    """
    Lagrange bases of every joint at inputs x (k,) or (N, k) on a padded table: (..., k, m).

    One configuration: the product of ratios of `lagrange_basis` (3 numpy calls).  A batch:
    the same polynomial as barycentric weight * prefix product * suffix product of the
    differences x - x_c, O(m) instead of O(m^2) per value (2-3x faster for 1000 queries;
    equal to ~1e-16).  Both are exact at the nodes (a zero factor kills every other basis).
    """
    nodes, inv_diff, unit, mask, shift, weights = stacked
    if x.ndim == 1:
        return ((x[:, None, None] - nodes[:, None, :]) * inv_diff + unit).prod(axis=-1)
    # Node axis first, (m, N, k): each prefix / suffix step is one product of whole slabs
    # (np.cumprod along a short last axis loops per row: twice as slow).
    differences = x[None] * mask.T[:, None, :] + shift.T[:, None, :]
    prefix, suffix = np.empty_like(differences), np.empty_like(differences)
    m = len(differences)
    prefix[0] = suffix[-1] = 1.0
    for a in range(1, m):
        np.multiply(prefix[a - 1], differences[a - 1], out=prefix[a])
        np.multiply(suffix[m - a], differences[m - a], out=suffix[m - a - 1])
    return np.moveaxis(prefix * suffix, 0, -1) * weights


def _basis_derivative_table(x: np.ndarray, stacked: tuple) -> np.ndarray:
    """Return the Lagrange basis derivatives of every joint at x (k,) or (N, k): (..., k, m)."""
    nodes, inv_diff, unit = stacked[:3]
    ratio = (x[..., :, None, None] - nodes[:, None, :]) * inv_diff + unit
    return _product_derivative(ratio, inv_diff)


def _balanced_split(grid: tuple) -> int:
    """Return how many leading joints to contract first: lead and rest nodes near sqrt(size)."""
    leads = np.cumprod(grid)[:-1]
    if not len(leads):
        return len(grid)            # one joint: everything is lead
    return int(np.argmin(np.abs(np.log(leads) - np.log(np.prod(grid)) / 2))) + 1


def coarse_chains(chains) -> list:
    """
    Return (index, misfit) of the PSOM chains whose nodes cannot hold a revolute joint.

    Those whose revolute_misfit is above REVOLUTE_TOLERANCE (5 nodes over ur5's 2 pi: 0.12):
    their model is off by about that share of each link's reach between the nodes, and
    online learning on a trajectory runs off with it (docs/LEARNERS.md, phase 8).
    """
    misfits = [(j, chain.revolute_misfit()) for j, chain in enumerate(chains)
               if isinstance(chain, PSOM)]
    return [(j, misfit) for j, misfit in misfits if misfit > REVOLUTE_TOLERANCE]


class PSOM:
    """A PSOM over k joints with `grid[i]` nodes along joint i."""

    kind = 'psom'
    supports_online = True

    def __init__(self, lower: Sequence[float], upper: Sequence[float], grid: Sequence[int],
                 spacing: str = 'chebyshev'):
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.grid = tuple(int(g) for g in grid)
        if not (len(self.lower) == len(self.upper) == len(self.grid)):
            raise ValueError('lower, upper and grid need one entry per joint')
        self.spacing = spacing
        self.nodes = axis_nodes(self.lower, self.upper, self.grid, spacing)
        self._inv_diff = [_inverse_differences(nodes) for nodes in self.nodes]
        self._stacked = _stack_axes(self.nodes, self._inv_diff)
        self._split = _balanced_split(self.grid)
        self._size = int(np.prod(self.grid))
        self.weights = np.zeros(self.grid + (12,))
        self.weights[..., [0, 5, 10]] = 1.0     # identity until trained
        self._last_basis = (None, None, None)

    @property
    def n_inputs(self) -> int:
        """Return the number of joints of the chain."""
        return len(self.grid)

    @property
    def size(self) -> int:
        """Return the number of neurons (grid nodes)."""
        return self._size

    def training_inputs(self) -> np.ndarray:
        """All grid nodes, (size, k), in C order of the weight array."""
        return grid_points(self.nodes)

    def fit(self, q: np.ndarray, T: np.ndarray) -> None:
        """Assign observed poses to the neurons at their nodes; every node must be covered."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        index = []
        for j, nodes in enumerate(self.nodes):
            i = np.abs(q[:, j, None] - nodes[None]).argmin(axis=1)
            spacing = (self.upper[j] - self.lower[j]) / max(len(nodes), 1)
            if np.any(np.abs(q[:, j] - nodes[i]) > 1e-6 * max(spacing, 1.0)):
                raise ValueError(f'PSOM.fit: input joint {j} is not on the grid')
            index.append(i)
        flat = np.ravel_multi_index(index, self.grid)
        if len(np.unique(flat)) != self.size:
            raise ValueError(f'PSOM.fit: {len(np.unique(flat))} of {self.size} nodes covered')
        weights = self.weights.reshape(self.size, 12)
        weights[flat] = flatten_poses(np.asarray(T, dtype=float))

    def _bases(self, q: np.ndarray) -> list:
        """
        Return the per-joint bases at inputs q (N, k): a list of (N, grid[j]) arrays.

        All joints are evaluated together on the padded node table (see `_stack_axes`): a
        few numpy calls instead of a few per joint, as per-call overhead dominates the one
        configuration of a joint state.
        """
        if len(q) == 1:
            table = _basis_table(q[0], self._stacked)[None]
        else:
            table = _basis_table(q, self._stacked)
        return [table[:, j, :g] for j, g in enumerate(self.grid)]

    def _tensor_basis(self, q: np.ndarray):
        """
        Return the full basis H (size,) at one input, and the per-joint bases it is made of.

        Online learning takes the basis (`basis`: its Kalman step) and then updates at the
        same input (`learn`), so the last basis is kept and reused.  Its squared norm, which
        only `learn` needs, is left to `_squared_norm`: `basis` does not pay for it.
        """
        key = q.tobytes()
        if self._last_basis[0] != key:
            bases = self._axis_rows(_basis_table(q, self._stacked))
            H = bases[0]
            for b in bases[1:]:
                H = np.multiply.outer(H, b)
            self._last_basis = (key, H.ravel(), bases)
        _, H, bases = self._last_basis
        return H, bases

    def _squared_norm(self, bases: list) -> float:
        """Return |H|^2 of a tensor basis from its per-joint bases (separable: a product)."""
        return float(np.prod([b @ b for b in bases]))

    def basis(self, q: np.ndarray) -> np.ndarray:
        """
        Return H (size,) at one input q (k,): the raw output there is H @ weights (size, 12).

        The output is linear in the weights, which the online learner's least squares uses.
        """
        return self._tensor_basis(np.asarray(q, dtype=float).ravel())[0]

    def design(self, q: np.ndarray) -> np.ndarray:
        """Return the bases H (N, size) at inputs q (N, k) at once: raw outputs H @ weights."""
        return tensor_rows(self._bases(np.atleast_2d(np.asarray(q, dtype=float))))

    def _contract(self, bases: list) -> np.ndarray:
        """
        Contract the weights with per-joint bases, (N, 12), in query batches.

        The weights are viewed as a (lead, rest * 12) matrix, lead = the nodes of the first
        `_split` joints: one BLAS product with the leading tensor basis, then one batched
        (1 x rest) @ (rest x 12) product with the remaining tensor basis.  Balancing lead
        and rest keeps both steps large and few (a joint-by-joint contraction makes k - 1
        batched products of tiny matrices).
        """
        n = bases[0].shape[0]
        lead = int(np.prod(self.grid[:self._split]))
        rest = self.size // lead
        step = max(1, _BATCH_ELEMENTS // (rest * 13 + lead))
        flat_w = self.weights.reshape(lead, rest * 12)
        out = np.empty((n, 12))
        for start in range(0, n, step):
            sl = slice(start, start + step)
            head = tensor_rows([b[sl] for b in bases[:self._split]])
            acc = (head @ flat_w).reshape(len(head), rest, 12)
            tail = tensor_rows([b[sl] for b in bases[self._split:]], len(head))
            out[sl] = (tail[:, None, :] @ acc)[:, 0]
        return out

    def predict(self, q: np.ndarray) -> np.ndarray:
        """Raw interpolated poses (N, 4, 4) at inputs (N, k)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if len(q) == 1:
            return unflatten_poses(np.array([self.output_one(q[0])]))
        return unflatten_poses(self._contract(self._bases(q)))

    def output_one(self, q: np.ndarray) -> list:
        """Return the raw output at one input q (k,) as its top 3x4 rows, 12 floats."""
        return tensor_value_one(self.weights, self._axis_rows(_basis_table(q, self._stacked)))

    def jet_one(self, q: np.ndarray) -> tuple:
        """Return `output_one` and the k partials of the raw output there (12 floats each)."""
        return tensor_jet_one(self.weights, self._axis_rows(_basis_table(q, self._stacked)),
                              self._axis_rows(_basis_derivative_table(q, self._stacked)))

    def _axis_rows(self, table: np.ndarray) -> list:
        """Return the rows of a padded (k, m) table without their padding."""
        return [row[:g] for row, g in zip(table, self.grid)]

    def derivative(self, q: np.ndarray) -> np.ndarray:
        """
        Analytic partial derivatives of the raw output, (N, k, 4, 4).

        Row (query, j) of one contraction has joint j's basis derivative in place of its
        basis: one pass over the weights for all k partials (k passes cost 25x more for
        the one configuration of an online step).
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n, k = q.shape
        table = _basis_derivative_table(q, self._stacked)
        derivatives = [table[:, j, :g] for j, g in enumerate(self.grid)]
        out = np.zeros((n, k, 4, 4))
        rows = partial_bases(self._bases(q), derivatives)
        out[:, :, :3, :] = self._contract(rows).reshape(n, k, 3, 4)
        return out

    def shifted_weights(self, delta: np.ndarray,
                        weights: Optional[np.ndarray] = None) -> np.ndarray:
        """
        Return the weights (size, 12 m) of the map q -> N(q + delta): an encoder offset.

        `weights` (size, 12 m): those of m other maps of this chain's basis, side by side
        (default its own).

        Exact: a polynomial of degree g - 1 per joint shifted is one of the same degree, so
        its values at the nodes (the weights) are those of this map at the shifted nodes.
        """
        matrices = [lagrange_basis(nodes, nodes + d, inv)
                    for nodes, d, inv in zip(self.nodes, delta, self._inv_diff)]
        weights = self.weights if weights is None else weights
        return apply_per_axis(weights.reshape(self._size, -1), self.grid, matrices)

    def revolute_misfit(self) -> float:
        """
        Return how far off its nodes interpolate a revolute joint's cos and sin (of 1).

        The largest error over each joint's range, sampled at 257 points.  The chain's map
        is off by about this share of each link's reach wherever its nodes cannot follow:
        5 nodes hold cos/sin to 2e-4 over pi / 2 (paper5), to 0.12 over 2 pi (ur5).
        """
        misfit = 0.0
        for nodes, lower, upper in zip(self.nodes, self.lower, self.upper):
            x = np.linspace(lower, upper, 257)
            L = lagrange_basis(nodes, x)
            for f in (np.cos, np.sin):
                misfit = max(misfit, float(np.max(np.abs(L @ f(nodes) - f(x)))))
        return misfit

    def revolute_span(self) -> Optional[np.ndarray]:
        """
        Return Phi Phi^T (size, size), Phi the (1, cos q_i, sin q_i) tensor features at the nodes.

        The covariance of the node values of a correction phi(q)^T a with a ~ N(0, I): what
        a revolute chain's map, or a tool, an encoder offset or another link, can change
        (core.online's revolute prior).  None when revolute_misfit is above
        REVOLUTE_TOLERANCE: such node values are no revolute correction between the nodes.
        """
        if self.revolute_misfit() > REVOLUTE_TOLERANCE:
            return None
        Phi = tensor_rows([np.stack([np.ones_like(x), np.cos(x), np.sin(x)], axis=1)
                           for x in self.training_inputs().T])
        return Phi @ Phi.T

    def roughness(self) -> np.ndarray:
        """
        Return R (size, size): w^T R w is the mean of sum_j (d^2 y / dq_j^2)^2 over the box.

        y = H(q) @ w is one output number; the mean is over uniform q in [lower, upper], so
        R is the curvature of the map along each joint as a quadratic form in its weights
        (0 for outputs linear in each joint).  Exact: per joint, Gauss-Legendre quadrature
        of the Lagrange polynomials and their second derivatives; the joints multiply.
        """
        mass, curvature = zip(*(_axis_grams(n, lo, hi)
                                for n, lo, hi in zip(self.nodes, self.lower, self.upper)))
        R = np.zeros((self._size, self._size))
        for j in range(self.n_inputs):
            term = np.ones((1, 1))
            for i in range(self.n_inputs):
                term = np.kron(term, curvature[i] if i == j else mass[i])
            R += term
        return R

    def learn(self, q: np.ndarray, T: np.ndarray, rate: float) -> None:
        """
        Normalised Widrow-Hoff update: the output at q moves the fraction `rate` towards T.

        w_a += rate * H_a(q) * (x - y(q)) / sum_b H_b(q)^2, where y(q) = sum_a H_a(q) w_a and
        H_a is the tensor-product basis; then y(q) becomes y + rate * (x - y) exactly.
        """
        H, bases = self._tensor_basis(np.asarray(q, dtype=float).ravel())
        norm2 = self._squared_norm(bases)
        weights = self.weights.reshape(self._size, 12)
        error = flatten_poses(np.asarray(T, dtype=float)) - H @ weights
        weights += np.outer(H * (rate / norm2), error)

    def to_arrays(self) -> dict:
        """Grid, spacing, ranges and weights."""
        return {'grid': np.array(self.grid), 'spacing': np.array(self.spacing),
                'lower': self.lower, 'upper': self.upper, 'weights': self.weights}

    @classmethod
    def from_arrays(cls, arrays: dict) -> 'PSOM':
        """Rebuild from `to_arrays` output; shapes are checked."""
        psom = cls(arrays['lower'], arrays['upper'], [int(g) for g in arrays['grid']],
                   str(arrays['spacing']))
        weights = np.asarray(arrays['weights'], dtype=float)
        if weights.shape != psom.weights.shape:
            raise ValueError(f'PSOM weights have shape {weights.shape}, '
                             f'expected {psom.weights.shape}')
        psom.weights = weights.copy()
        return psom
