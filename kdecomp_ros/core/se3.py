"""
SE(3) helpers on batches of 4x4 homogeneous transforms.

Every function accepts arrays of shape (..., 4, 4) so that whole test sets are handled in
one call.  Network outputs are not exactly rigid, so the paper orthonormalises the rotation
part of every output with Gram-Schmidt before it is composed or inverted; `gram_schmidt`
and its derivative `gram_schmidt_tangent` do that here.
"""

import math
from typing import Sequence, Tuple

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    'exp_twist',
    'gram_schmidt',
    'gram_schmidt_tangent',
    'identity',
    'invert',
    'matrix_from_pose',
    'matrix_of_pose_floats',
    'pose_from_matrix',
    'quaternion_from_rotation',
    'quaternion_of_rows',
    'random_rotations',
    'rigid_product',
    'rigid_product_partials',
    'rotation_angle',
    'rotation_from_quaternion',
    'translation',
]


# Up to this many transforms, `gram_schmidt` loops in Python floats (numpy's per-call cost
# dominates small batches; past ~10 the vectorised path wins).
_FEW_TRANSFORMS = 8


def identity(*batch: int) -> np.ndarray:
    """Return identity transforms of shape (*batch, 4, 4)."""
    return np.broadcast_to(np.eye(4), (*batch, 4, 4)).copy()


def translation(xyz) -> np.ndarray:
    """Return the pure translation transform(s) for xyz of shape (..., 3)."""
    xyz = np.asarray(xyz, dtype=float)
    out = identity(*xyz.shape[:-1])
    out[..., :3, 3] = xyz
    return out


def invert(T: np.ndarray) -> np.ndarray:
    """Invert rigid transforms (rotation part assumed orthonormal)."""
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum('...ij,...j->...i', Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (np.cross costs several times more on small arrays)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _normalise(v: np.ndarray):
    norm = np.sqrt(np.sum(v * v, axis=-1, keepdims=True))
    return v / norm, norm


def gram_schmidt(T: np.ndarray) -> np.ndarray:
    """
    Orthonormalise the rotation part of transforms and reset the last row to (0, 0, 0, 1).

    The first column keeps its direction, the second is made orthogonal to it, and the third
    is their cross product, so the result is always a proper rotation (det +1).  A few
    transforms (the chain outputs of one configuration: every joint state's answer) take
    a Python-float path, 5x cheaper than the ~15 NumPy calls of the batch path and equal
    to it.
    """
    if T.size <= _FEW_TRANSFORMS * 16:
        try:
            tops = T.reshape(-1, 16)[:, :12].tolist()
            return np.array([_gram_schmidt_one(top) for top in tops],
                            dtype=float).reshape(T.shape)
        except ZeroDivisionError:
            pass                # a zero column: NumPy's inf / nan, as for a batch
    # Component planes first, (3, 2, ...) contiguous: each step is a product of whole slabs,
    # not a reduction over a strided axis of length 3 (a third faster for 2 x 1000 poses).
    (x0, y0), (x1, y1), (x2, y2) = np.ascontiguousarray(
        np.moveaxis(T[..., :3, :2], (-2, -1), (0, 1)))
    norm = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = x0 / norm, x1 / norm, x2 / norm
    dot = x0 * y0 + x1 * y1 + x2 * y2
    y0, y1, y2 = y0 - dot * x0, y1 - dot * x1, y2 - dot * x2
    norm = np.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    y0, y1, y2 = y0 / norm, y1 / norm, y2 / norm
    out = np.zeros(T.shape, dtype=float)
    for row, (x, y, z) in enumerate(((x0, y0, x1 * y2 - x2 * y1), (x1, y1, x2 * y0 - x0 * y2),
                                     (x2, y2, x0 * y1 - x1 * y0))):
        out[..., row, 0] = x
        out[..., row, 1] = y
        out[..., row, 2] = z
    out[..., :3, 3] = T[..., :3, 3]
    out[..., 3, 3] = 1.0
    return out


def _gram_schmidt_one(top: Sequence[float]) -> list:
    """Return `gram_schmidt` (4 rows) of one transform given by its top 3x4 rows, 12 floats."""
    a00, a01, _, a03, a10, a11, _, a13, a20, a21, _, a23 = top
    norm = math.sqrt(a00 * a00 + a10 * a10 + a20 * a20)
    x0, x1, x2 = a00 / norm, a10 / norm, a20 / norm
    dot = x0 * a01 + x1 * a11 + x2 * a21
    u0, u1, u2 = a01 - dot * x0, a11 - dot * x1, a21 - dot * x2
    norm = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    y0, y1, y2 = u0 / norm, u1 / norm, u2 / norm
    return [[x0, y0, x1 * y2 - x2 * y1, a03], [x1, y1, x2 * y0 - x0 * y2, a13],
            [x2, y2, x0 * y1 - x1 * y0, a23], [0.0, 0.0, 0.0, 1.0]]


def _product_one(a: list, b: list) -> list:
    """
    Return the product a b (4 rows) of two 4x4 matrices given as 4 rows of floats.

    Each is a transform (last row 0, 0, 0, 1) or a tangent of one (0, 0, 0, 0).
    """
    (b00, b01, b02, b03), (b10, b11, b12, b13), (b20, b21, b22, b23), (_, _, _, b33) = b
    return [[r0 * b00 + r1 * b10 + r2 * b20, r0 * b01 + r1 * b11 + r2 * b21,
             r0 * b02 + r1 * b12 + r2 * b22, r0 * b03 + r1 * b13 + r2 * b23 + r3 * b33]
            for r0, r1, r2, r3 in a[:3]] + [[0.0, 0.0, 0.0, a[3][3] * b33]]


def rigid_product(tops: Sequence[Sequence[float]]) -> np.ndarray:
    """
    Return the product (4, 4) of transforms given by their top 3x4 rows (12 floats each).

    Each is orthonormalised first, so this is `compose(gram_schmidt(...))` of the chain
    outputs of one configuration, in Python floats: a joint state's answer, where NumPy's
    per-call cost on 4x4 arrays would be most of the time.  A zero column raises
    ZeroDivisionError (the batch path gives inf / nan there).
    """
    out = _gram_schmidt_one(tops[0])
    for top in tops[1:]:
        out = _product_one(out, _gram_schmidt_one(top))
    return np.array(out)


def rigid_product_partials(jets: Sequence[tuple]) -> np.ndarray:
    """
    Return the partial derivatives (n, 4, 4) of `rigid_product` from each factor's jet.

    A jet: (top 12 floats, [its partials' tops]).  The partial along factor j's p is
    N_1 ... N_{j-1} dN_j N_{j+1} ... N_d, dN_j Gram-Schmidt's tangent at the top along p
    (eq. 12): the Jacobian of one configuration, in Python floats.  A zero column raises
    ZeroDivisionError.
    """
    outs = [_gram_schmidt_one(top) for top, _ in jets]
    before = [None]                     # None: the identity, no product needed
    for out in outs[:-1]:
        before.append(out if before[-1] is None else _product_one(before[-1], out))
    after = [None]
    for out in outs[:0:-1]:
        after.append(out if after[-1] is None else _product_one(out, after[-1]))
    parts = []
    for (top, partials), pre, post in zip(jets, before, after[::-1]):
        for partial in partials:
            part = _tangent_one(top, partial)
            if pre is not None:
                part = _product_one(pre, part)
            if post is not None:
                part = _product_one(part, post)
            parts.append(part)
    return np.array(parts)


def _tangent_one(top: Sequence[float], direction: Sequence[float]) -> list:
    """Return `gram_schmidt_tangent` (4 rows) of one transform along one, both as 12 floats."""
    a00, a01, _, _, a10, a11, _, _, a20, a21, _, _ = top
    b00, b01, _, b03, b10, b11, _, b13, b20, b21, _, b23 = direction
    n0 = math.sqrt(a00 * a00 + a10 * a10 + a20 * a20)
    x0, x1, x2 = a00 / n0, a10 / n0, a20 / n0
    dot = x0 * b00 + x1 * b10 + x2 * b20
    dx0, dx1, dx2 = (b00 - dot * x0) / n0, (b10 - dot * x1) / n0, (b20 - dot * x2) / n0
    xc1 = x0 * a01 + x1 * a11 + x2 * a21
    u0, u1, u2 = a01 - xc1 * x0, a11 - xc1 * x1, a21 - xc1 * x2
    nu = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    y0, y1, y2 = u0 / nu, u1 / nu, u2 / nu
    dot = dx0 * a01 + dx1 * a11 + dx2 * a21 + x0 * b01 + x1 * b11 + x2 * b21
    du0, du1, du2 = b01 - dot * x0 - xc1 * dx0, b11 - dot * x1 - xc1 * dx1, \
        b21 - dot * x2 - xc1 * dx2
    dot = y0 * du0 + y1 * du1 + y2 * du2
    dy0, dy1, dy2 = (du0 - dot * y0) / nu, (du1 - dot * y1) / nu, (du2 - dot * y2) / nu
    # d(x cross y) = dx cross y + x cross dy
    return [[dx0, dy0, dx1 * y2 - dx2 * y1 + x1 * dy2 - x2 * dy1, b03],
            [dx1, dy1, dx2 * y0 - dx0 * y2 + x2 * dy0 - x0 * dy2, b13],
            [dx2, dy2, dx0 * y1 - dx1 * y0 + x0 * dy1 - x1 * dy0, b23],
            [0.0, 0.0, 0.0, 0.0]]


def gram_schmidt_tangent(T: np.ndarray, dT: np.ndarray) -> np.ndarray:
    """
    Directional derivative of `gram_schmidt` at T along dT (both (..., 4, 4)).

    Used for exact Jacobians of orthonormalised network outputs (eq. 12 of the paper).
    T broadcasts against dT, so one pose can be paired with several directions.  The
    partials of one configuration take a Python-float path, as `gram_schmidt` does (5x
    cheaper than the ~25 NumPy calls below, which cost 90 us for one chain's partials).
    """
    shape = np.broadcast_shapes(T.shape, dT.shape)
    if np.prod(shape) <= _FEW_TRANSFORMS * 16:
        try:
            pairs = zip(np.broadcast_to(T, shape).reshape(-1, 16)[:, :12].tolist(),
                        np.broadcast_to(dT, shape).reshape(-1, 16)[:, :12].tolist())
            return np.array([_tangent_one(t, d) for t, d in pairs], dtype=float).reshape(shape)
        except ZeroDivisionError:
            pass                # a zero column: NumPy's inf / nan, as for a batch
    c0, c1 = T[..., :3, 0], T[..., :3, 1]
    d0, d1 = dT[..., :3, 0], dT[..., :3, 1]
    x, n0 = _normalise(c0)
    dx = (d0 - np.sum(x * d0, axis=-1, keepdims=True) * x) / n0
    xc1 = np.sum(x * c1, axis=-1, keepdims=True)
    u = c1 - xc1 * x
    y, nu = _normalise(u)
    du = d1 - (np.sum(dx * c1, axis=-1, keepdims=True)
               + np.sum(x * d1, axis=-1, keepdims=True)) * x - xc1 * dx
    dy = (du - np.sum(y * du, axis=-1, keepdims=True) * y) / nu
    out = np.zeros(shape, dtype=float)
    out[..., :3, 0] = dx
    out[..., :3, 1] = dy
    out[..., :3, 2] = _cross(dx, y) + _cross(x, dy)
    out[..., :3, 3] = dT[..., :3, 3]
    return out


def exp_twist(twist: Sequence[float]) -> np.ndarray:
    """
    Return the rigid transform (4, 4) exp of the twist (wx, wy, wz, vx, vy, vz).

    The closed form (Rodrigues' rotation, and V v for the translation) of the matrix
    exponential of [w]x v; 0 0, in Python floats: a tenth of scipy.linalg.expm's cost
    for the one 4x4 an online step applies per place.  Below 1e-3 rad the coefficients
    are their Taylor series (the closed forms lose digits by cancellation there).
    """
    wx, wy, wz, vx, vy, vz = np.asarray(twist, dtype=float).tolist()
    t2 = wx * wx + wy * wy + wz * wz
    if t2 < 1e-6:
        a = 1.0 - t2 / 6.0 + t2 * t2 / 120.0                     # sin t / t
        b = 0.5 - t2 / 24.0 + t2 * t2 / 720.0                     # (1 - cos t) / t^2
        c = 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0             # (t - sin t) / t^3
    else:
        t = math.sqrt(t2)
        a, b, c = math.sin(t) / t, (1.0 - math.cos(t)) / t2, (t - math.sin(t)) / (t2 * t)
    # K = [w]x and K^2 = w w^T - t^2 I; R = I + a K + b K^2, V = I + b K + c K^2.
    K = ((0.0, -wz, wy), (wz, 0.0, -wx), (-wy, wx, 0.0))
    w, v = (wx, wy, wz), (vx, vy, vz)
    rows = []
    for i in range(3):
        K2 = [w[i] * w[j] - (t2 if i == j else 0.0) for j in range(3)]
        R = [(i == j) + a * K[i][j] + b * K2[j] for j in range(3)]
        V = [(i == j) + b * K[i][j] + c * K2[j] for j in range(3)]
        rows.append(R + [V[0] * v[0] + V[1] * v[1] + V[2] * v[2]])
    rows.append([0.0, 0.0, 0.0, 1.0])
    return np.array(rows)


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle in radians of R_a^T R_b, robust near 0 and pi (atan2 form)."""
    M = np.einsum('...ji,...jk->...ik', R_a, R_b)
    cos = (np.trace(M, axis1=-2, axis2=-1) - 1.0) / 2.0
    skew = np.stack([M[..., 2, 1] - M[..., 1, 2],
                     M[..., 0, 2] - M[..., 2, 0],
                     M[..., 1, 0] - M[..., 0, 1]], axis=-1)
    sin = np.linalg.norm(skew, axis=-1) / 2.0
    return np.arctan2(sin, cos)


def random_rotations(std_rad: float, count: int, rng: np.random.Generator) -> np.ndarray:
    """Small random rotations (count, 3, 3): rotation vectors with N(0, std) components."""
    return Rotation.from_rotvec(rng.normal(0.0, std_rad, size=(count, 3))).as_matrix()


def quaternion_from_rotation(R: np.ndarray) -> np.ndarray:
    """
    Convert rotation matrices (..., 3, 3) to unit quaternions (..., 4) in (x, y, z, w), w >= 0.

    Plain NumPy (Shepperd's method: take the largest of w, x, y, z from the diagonal, the
    rest from the off-diagonal terms), because scipy's Rotation costs ~100 us per call and
    the nodes convert one pose per message.
    """
    R = np.asarray(R, dtype=float)
    if R.shape == (3, 3):
        return _quaternion_from_one_rotation(R)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    # 4 * each component squared; the largest one is computed directly, stably.
    cand = np.stack([1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22,
                     1 + m00 + m11 + m22], axis=-1)
    k = cand.argmax(axis=-1)
    t = np.take_along_axis(cand, k[..., None], axis=-1)[..., 0]
    s = 0.5 / np.sqrt(np.maximum(t, 1e-300))
    d21, d12 = R[..., 2, 1], R[..., 1, 2]
    d02, d20 = R[..., 0, 2], R[..., 2, 0]
    d10, d01 = R[..., 1, 0], R[..., 0, 1]
    q = np.empty(R.shape[:-2] + (4,))
    rows = {
        0: (t, d01 + d10, d02 + d20, d21 - d12),
        1: (d01 + d10, t, d12 + d21, d02 - d20),
        2: (d02 + d20, d12 + d21, t, d10 - d01),
        3: (d21 - d12, d02 - d20, d10 - d01, t),
    }
    for case, comps in rows.items():
        mask = k == case
        if np.any(mask):
            q[mask] = np.stack([c[mask] for c in comps], axis=-1) * s[mask][..., None]
    q *= np.where(q[..., 3:] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _quaternion_from_one_rotation(R: np.ndarray) -> np.ndarray:
    """Shepperd's method for a single matrix (the per-message case)."""
    return np.array(quaternion_of_rows(R.tolist()))


def quaternion_of_rows(rows) -> Tuple[float, float, float, float]:
    """
    Return the unit quaternion (x, y, z, w), w >= 0, of one rotation given as 3 rows of floats.

    Shepperd's method in Python floats: for the one pose of a message, cheaper than any
    NumPy call (the rows may be those of a 4x4 transform: only 3 x 3 entries are read).
    """
    (m00, m01, m02, *_), (m10, m11, m12, *_), (m20, m21, m22, *_) = rows[:3]
    trace = m00 + m11 + m22
    if trace >= max(m00, m11, m22):
        w = 0.5 * math.sqrt(max(1.0 + trace, 0.0))
        q = ((m21 - m12) / (4 * w), (m02 - m20) / (4 * w), (m10 - m01) / (4 * w), w)
    elif m00 >= m11 and m00 >= m22:
        x = 0.5 * math.sqrt(max(1.0 + m00 - m11 - m22, 0.0))
        q = (x, (m01 + m10) / (4 * x), (m02 + m20) / (4 * x), (m21 - m12) / (4 * x))
    elif m11 >= m22:
        y = 0.5 * math.sqrt(max(1.0 - m00 + m11 - m22, 0.0))
        q = ((m01 + m10) / (4 * y), y, (m12 + m21) / (4 * y), (m02 - m20) / (4 * y))
    else:
        z = 0.5 * math.sqrt(max(1.0 - m00 - m11 + m22, 0.0))
        q = ((m02 + m20) / (4 * z), (m12 + m21) / (4 * z), z, (m10 - m01) / (4 * z))
    scale = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[3] < 0:
        scale = -scale
    return q[0] / scale, q[1] / scale, q[2] / scale, q[3] / scale


def rotation_from_quaternion(quaternion: np.ndarray) -> np.ndarray:
    """Convert quaternions (..., 4) in (x, y, z, w) to rotation matrices; normalised first."""
    q = np.asarray(quaternion, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_of_pose_floats(position: Sequence[float], quaternion: Sequence[float]
                          ) -> np.ndarray:
    """
    Return the transform (4, 4) of one position (3,) and unit quaternion (x, y, z, w).

    `matrix_from_pose` for the one pose of a message, in Python floats (its ~20 NumPy
    calls cost more than the arithmetic); the quaternion is normalised first as there.
    """
    x, y, z, w = quaternion
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    px, py, pz = position
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w), px],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w), py],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y), pz],
                     [0.0, 0.0, 0.0, 1.0]])


def pose_from_matrix(T: np.ndarray):
    """Split transforms into positions (..., 3) and quaternions (..., 4) in (x, y, z, w)."""
    T = np.asarray(T, dtype=float)
    return T[..., :3, 3].copy(), quaternion_from_rotation(T[..., :3, :3])


def matrix_from_pose(position, quaternion) -> np.ndarray:
    """Build transforms from positions (..., 3) and quaternions (..., 4) in (x, y, z, w)."""
    position = np.asarray(position, dtype=float)
    out = identity(*position.shape[:-1])
    out[..., :3, :3] = rotation_from_quaternion(quaternion)
    out[..., :3, 3] = position
    return out
