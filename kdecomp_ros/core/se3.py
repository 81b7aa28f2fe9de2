"""
SE(3) helpers on batches of 4x4 homogeneous transforms.

Every function accepts arrays of shape (..., 4, 4) so that whole test sets are handled in
one call.  Network outputs are not exactly rigid, so the paper orthonormalises the rotation
part of every output with Gram-Schmidt before it is composed or inverted; `gram_schmidt`
and its derivative `gram_schmidt_tangent` do that here.
"""

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    'gram_schmidt',
    'gram_schmidt_tangent',
    'identity',
    'invert',
    'matrix_from_pose',
    'pose_from_matrix',
    'random_rotations',
    'rotation_angle',
    'translation',
]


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
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / norm, norm


def gram_schmidt(T: np.ndarray) -> np.ndarray:
    """
    Orthonormalise the rotation part of transforms and reset the last row to (0, 0, 0, 1).

    The first column keeps its direction, the second is made orthogonal to it, and the third
    is their cross product, so the result is always a proper rotation (det +1).
    """
    c0 = T[..., :3, 0]
    c1 = T[..., :3, 1]
    x, _ = _normalise(c0)
    u = c1 - np.sum(x * c1, axis=-1, keepdims=True) * x
    y, _ = _normalise(u)
    out = np.zeros(np.broadcast_shapes(T.shape), dtype=float)
    out[..., :3, 0] = x
    out[..., :3, 1] = y
    out[..., :3, 2] = _cross(x, y)
    out[..., :3, 3] = T[..., :3, 3]
    out[..., 3, 3] = 1.0
    return out


def gram_schmidt_tangent(T: np.ndarray, dT: np.ndarray) -> np.ndarray:
    """
    Directional derivative of `gram_schmidt` at T along dT (both (..., 4, 4)).

    Used for exact Jacobians of orthonormalised network outputs (eq. 12 of the paper).
    T broadcasts against dT, so one pose can be paired with several directions.
    """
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
    shape = np.broadcast_shapes(T.shape, dT.shape)
    out = np.zeros(shape, dtype=float)
    out[..., :3, 0] = dx
    out[..., :3, 1] = dy
    out[..., :3, 2] = _cross(dx, y) + _cross(x, dy)
    out[..., :3, 3] = dT[..., :3, 3]
    return out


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


def pose_from_matrix(T: np.ndarray):
    """Split transforms into positions (..., 3) and quaternions (..., 4) in (x, y, z, w)."""
    T = np.asarray(T, dtype=float)
    flat = T.reshape(-1, 4, 4)
    quat = Rotation.from_matrix(flat[:, :3, :3]).as_quat()
    return T[..., :3, 3].copy(), quat.reshape(*T.shape[:-2], 4)


def matrix_from_pose(position, quaternion) -> np.ndarray:
    """Build transforms from positions (..., 3) and unit quaternions (..., 4) in (x, y, z, w)."""
    position = np.asarray(position, dtype=float)
    quaternion = np.asarray(quaternion, dtype=float)
    out = identity(*position.shape[:-1])
    out[..., :3, :3] = Rotation.from_quat(quaternion.reshape(-1, 4)).as_matrix().reshape(
        *quaternion.shape[:-1], 3, 3)
    out[..., :3, 3] = position
    return out
