"""
Grid nodes and training inputs: the joint-space grids every chain learner is trained on.

Each chain learner (PSOM, GMM, trig) places `grid[i]` nodes along joint i of its range and is
trained offline on the full tensor grid of those nodes (the sweep of Algorithms 1-2).  The
node positions and the C-order enumeration of the grid live here, once, so that no learner
has to import another learner.
"""

from typing import List, Sequence

import numpy as np

__all__ = ['SPACINGS', 'apply_per_axis', 'axis_nodes', 'grid_nodes', 'grid_points',
           'partial_bases', 'tensor_jet_one', 'tensor_rows', 'tensor_value_one']

SPACINGS = ('chebyshev', 'equidistant')


def grid_nodes(lower: float, upper: float, count: int, spacing: str) -> np.ndarray:
    """
    Return the node positions of one grid axis over [lower, upper], ascending.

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


def axis_nodes(lower: Sequence[float], upper: Sequence[float], grid: Sequence[int],
               spacing: str) -> List[np.ndarray]:
    """Return the nodes of every joint of a chain: one `grid_nodes` array per joint."""
    return [grid_nodes(lo, hi, g, spacing) for lo, hi, g in zip(lower, upper, grid)]


def grid_points(nodes: Sequence[np.ndarray]) -> np.ndarray:
    """Return every node of the tensor grid, (prod(len(nodes)), k), joint 0 slowest (C order)."""
    mesh = np.meshgrid(*nodes, indexing='ij')
    return np.stack([m.ravel() for m in mesh], axis=-1)


def apply_per_axis(weights: np.ndarray, shape: Sequence[int],
                   matrices: Sequence[np.ndarray]) -> np.ndarray:
    """
    Return tensor-product weights (prod(shape), m) with matrix i applied along axis i.

    A tensor-product basis whose per-axis factor maps as b_i(x') = b_i(x) @ M_i has, at x',
    the weights of M_0 (x) ... (x) M_k times those at x: one small product per axis
    instead of a (prod(shape))^2 matrix.  Each is one broadcast matmul on a (before, axis,
    after) view: half the cost of tensordot and moveaxis on paper5's chains.
    """
    m = weights.shape[-1]
    W, before, after = weights, 1, weights.size
    for size, M in zip(shape, matrices):
        after //= size
        W = np.matmul(M, W.reshape(before, size, after))
        before *= size
    return W.reshape(-1, m)


def partial_bases(bases: Sequence[np.ndarray],
                  derivatives: Sequence[np.ndarray]) -> List[np.ndarray]:
    """
    Return the per-axis bases (N * k, m_i) of all k partial derivatives of a tensor basis.

    `bases` and `derivatives`: per axis i, the basis and its derivative at N inputs, each
    (N, m_i).  Row n * k + j takes axis j's derivative and every other axis's basis, so the
    tensor product of the rows is d/dq_j of the tensor basis at input n: one contraction
    with the weights gives every partial, instead of one contraction per joint.
    """
    k = len(bases)
    own = np.eye(k, dtype=bool)[:, :, None]                     # (partial j, axis i, 1)
    return [np.where(own[:, i], d[:, None], b[:, None]).reshape(-1, b.shape[1])
            for i, (b, d) in enumerate(zip(bases, derivatives))]


def tensor_value_one(weights: np.ndarray, bases: Sequence) -> list:
    """
    Return the value (as a list) at one input of the tensor-product map with these weights.

    `weights` (prod of sizes, ...) in C order of the axes, `bases` the per-axis basis at the
    input (m_i each).  The leading axis is contracted first, one small product per axis:
    for one configuration (a joint state's answer) no tensor basis is built.
    """
    out = weights
    for b in bases:
        out = np.dot(b, out.reshape(len(b), -1))
    return out.tolist()


def tensor_jet_one(weights: np.ndarray, bases: Sequence, derivatives: Sequence) -> tuple:
    """
    Return the value and the k partials (lists) at one input, as `tensor_value_one`.

    Partial i continues the value's contraction of the axes before i with axis i's
    derivative, so k partials cost ~k^2 / 2 small products, not k^2.
    """
    prefix, partials = weights, []
    for i, (b, d) in enumerate(zip(bases, derivatives)):
        flat = prefix.reshape(len(b), -1)
        partial = np.dot(d, flat)
        for later in bases[i + 1:]:
            partial = np.dot(later, partial.reshape(len(later), -1))
        partials.append(partial.tolist())
        prefix = np.dot(b, flat)
    return prefix.tolist(), partials


def tensor_rows(bases: list, n: int = 0) -> np.ndarray:
    """Tensor-product basis per query, (n, prod of sizes), C order of the weights; no bases: 1."""
    if not bases:
        return np.ones((n, 1))
    out = bases[0]
    for b in bases[1:]:
        out = (out[:, :, None] * b[:, None, :]).reshape(len(out), -1)
    return out
