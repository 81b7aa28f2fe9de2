"""
Parameterized Self-Organizing Map: tensor-product Lagrange interpolation on a grid.

Each neuron sits at a node of a rectangular grid in joint space and stores the 12 pose
numbers observed there.  The map's output is the Lagrange interpolant through all nodes.
For online use the neuron weights are adapted by normalised least mean squares (the
Widrow-Hoff rule of eq. 17), written in the normalised form in which learning rate 1 makes
the output at the presented input equal the presented sample.
"""

import functools
from typing import Sequence

import numpy as np

from .learner import flatten_poses, unflatten_poses

__all__ = ['PSOM', 'grid_nodes', 'lagrange_basis', 'lagrange_basis_derivative']

SPACINGS = ('chebyshev', 'equidistant')

# Elements allowed in one intermediate array during batch evaluation (8 bytes each).
_BATCH_ELEMENTS = 1 << 23


def grid_nodes(lower: float, upper: float, count: int, spacing: str) -> np.ndarray:
    """
    Node positions of one grid axis over [lower, upper], ascending.

    'chebyshev' uses the Chebyshev points of the first kind (interior, clustered at the
    ends: the least interpolation error for smooth functions); 'equidistant' includes both
    ends.  A single node sits in the middle of the range.
    """
    if count < 1:
        raise ValueError(f'grid needs at least 1 node per joint, got {count}')
    if spacing not in SPACINGS:
        raise ValueError(f'spacing must be one of {SPACINGS}, got {spacing!r}')
    mid, half = (lower + upper) / 2.0, (upper - lower) / 2.0
    if count == 1:
        return np.array([mid])
    if spacing == 'equidistant':
        return np.linspace(lower, upper, count)
    k = np.arange(count)
    nodes = mid - half * np.cos((2 * k + 1) * np.pi / (2 * count))
    if count % 2:
        nodes[count // 2] = mid     # exactly, so a mid-range reference lies on the grid
    return nodes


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


def lagrange_basis_derivative(nodes: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Evaluate the Lagrange basis derivatives at x: shape (N, m); exact at nodes too."""
    m = len(nodes)
    inv_diff = _inverse_differences(nodes)
    ratio = (x[:, None, None] - nodes[None, None, :]) * inv_diff[None] + np.eye(m)  # (N, a, c)
    out = np.zeros((len(x), m))
    for b in range(m):
        # d/dx of prod_c (x - x_c)/(x_a - x_c) picks factor b out: 1/(x_a - x_b) * rest.
        others = ratio.copy()
        others[:, :, b] = 1.0
        out += others.prod(axis=2) * inv_diff[:, b][None]
    return out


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
        self.nodes = [grid_nodes(lo, hi, g, spacing)
                      for lo, hi, g in zip(self.lower, self.upper, self.grid)]
        self._inv_diff = [_inverse_differences(nodes) for nodes in self.nodes]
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
        return int(np.prod(self.grid))

    def training_inputs(self) -> np.ndarray:
        """All grid nodes, (size, k), in C order of the weight array."""
        mesh = np.meshgrid(*self.nodes, indexing='ij')
        return np.stack([m.ravel() for m in mesh], axis=-1)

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

    def _bases(self, q: np.ndarray, derivative_joint: int = -1) -> list:
        return [lagrange_basis_derivative(nodes, q[:, j]) if j == derivative_joint
                else lagrange_basis(nodes, q[:, j], inv)
                for j, (nodes, inv) in enumerate(zip(self.nodes, self._inv_diff))]

    def _tensor_basis(self, q: np.ndarray):
        """
        Return the full basis H (size,) at one input, and its squared norm.

        Online learning predicts and then updates at the same input, so the last basis is
        kept and reused.
        """
        key = q.tobytes()
        if self._last_basis[0] != key:
            bases = [b[0] for b in self._bases(q[None])]
            H = bases[0]
            for b in bases[1:]:
                H = np.multiply.outer(H, b)
            # The tensor-product basis is separable: its squared norm is a product of norms.
            norm2 = float(np.prod([b @ b for b in bases]))
            self._last_basis = (key, H.ravel(), norm2)
        return self._last_basis[1], self._last_basis[2]

    def basis(self, q: np.ndarray) -> np.ndarray:
        """
        Return H (size,) at one input q (k,): the raw output there is H @ weights (size, 12).

        The output is linear in the weights, which the online learner's least squares uses.
        """
        return self._tensor_basis(np.asarray(q, dtype=float).ravel())[0]

    def _contract(self, bases: list) -> np.ndarray:
        """Contract the weights with per-joint bases one joint at a time, in query batches."""
        n = bases[0].shape[0]
        per_query = max(self.size // self.grid[0], 1) * 12
        step = max(1, _BATCH_ELEMENTS // per_query)
        flat_w = self.weights.reshape(self.grid[0], -1)
        out = np.empty((n, 12))
        for start in range(0, n, step):
            sl = slice(start, start + step)
            acc = bases[0][sl] @ flat_w                       # (n, rest of the grid * 12)
            for b, m in zip(bases[1:], self.grid[1:]):
                # A batched (1 x m) @ (m x rest) product per query: BLAS, not einsum loops.
                acc = (b[sl][:, None, :] @ acc.reshape(len(acc), m, -1))[:, 0]
            out[sl] = acc
        return out

    def predict(self, q: np.ndarray) -> np.ndarray:
        """Raw interpolated poses (N, 4, 4) at inputs (N, k)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if len(q) == 1:
            H, _ = self._tensor_basis(q[0])
            return unflatten_poses((H @ self.weights.reshape(self.size, 12))[None])
        return unflatten_poses(self._contract(self._bases(q)))

    def derivative(self, q: np.ndarray) -> np.ndarray:
        """Analytic partial derivatives of the raw output, (N, k, 4, 4)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        out = np.zeros((len(q), self.n_inputs, 4, 4))
        for j in range(self.n_inputs):
            out[:, j, :3, :] = self._contract(self._bases(q, j)).reshape(-1, 3, 4)
        return out

    def learn(self, q: np.ndarray, T: np.ndarray, rate: float) -> None:
        """
        Normalised Widrow-Hoff update: the output at q moves the fraction `rate` towards T.

        w_a += rate * H_a(q) * (x - y(q)) / sum_b H_b(q)^2, where y(q) = sum_a H_a(q) w_a and
        H_a is the tensor-product basis; then y(q) becomes y + rate * (x - y) exactly.
        """
        H, norm2 = self._tensor_basis(np.asarray(q, dtype=float).ravel())
        weights = self.weights.reshape(self.size, 12)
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
