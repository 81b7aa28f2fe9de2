"""SE(3) helpers: Gram-Schmidt, inverses, quaternions."""

from kdecomp_ros.core import se3
import numpy as np
import pytest


def _random_transforms(rng, count):
    R = se3.random_rotations(1.0, count, rng)
    T = se3.identity(count)
    T[:, :3, :3] = R
    T[:, :3, 3] = rng.normal(size=(count, 3))
    return T


def test_gram_schmidt_gives_proper_rotations():
    rng = np.random.default_rng(0)
    T = _random_transforms(rng, 50)
    noisy = T + rng.normal(0, 0.05, size=T.shape)
    out = se3.gram_schmidt(noisy)
    R = out[:, :3, :3]
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(out[:, 3], [0, 0, 0, 1])
    assert np.allclose(out[:, :3, 3], noisy[:, :3, 3])
    # Already rigid transforms are left unchanged.
    assert np.allclose(se3.gram_schmidt(T), T, atol=1e-12)


def test_invert_is_inverse():
    T = _random_transforms(np.random.default_rng(1), 20)
    assert np.allclose(se3.invert(T) @ T, np.eye(4), atol=1e-12)


def test_gram_schmidt_tangent_matches_finite_differences():
    rng = np.random.default_rng(2)
    T = _random_transforms(rng, 5) + rng.normal(0, 0.1, size=(5, 4, 4))
    dT = rng.normal(size=(5, 4, 4))
    h = 1e-6
    fd = (se3.gram_schmidt(T + h * dT) - se3.gram_schmidt(T - h * dT)) / (2 * h)
    assert np.allclose(se3.gram_schmidt_tangent(T, dT), fd, atol=1e-7)


def test_quaternion_round_trip():
    T = _random_transforms(np.random.default_rng(3), 10)
    p, q = se3.pose_from_matrix(T)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    assert np.allclose(se3.matrix_from_pose(p, q), T, atol=1e-12)


@pytest.mark.parametrize('angle', [0.0, 1e-9, 0.3, np.pi - 1e-9, np.pi])
def test_rotation_angle(angle):
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    from scipy.spatial.transform import Rotation
    R = Rotation.from_rotvec(axis * angle).as_matrix()
    assert se3.rotation_angle(np.eye(3), R) == pytest.approx(angle, abs=1e-8)


def test_quaternions_match_scipy_and_survive_every_branch():
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(4)
    R = se3.random_rotations(2.0, 200, rng)
    # Rotations by pi about each axis exercise the x, y and z branches of Shepperd's method.
    R = np.concatenate([R, np.diag([1.0, -1, -1])[None], np.diag([-1.0, 1, -1])[None],
                        np.diag([-1.0, -1, 1])[None], np.eye(3)[None]])
    q = se3.quaternion_from_rotation(R)
    reference = Rotation.from_matrix(R).as_quat()
    reference *= np.where(reference[:, 3:] < 0, -1.0, 1.0)
    same = np.minimum(np.abs(q - reference).max(axis=1), np.abs(q + reference).max(axis=1))
    assert same.max() < 1e-12
    assert np.allclose(se3.rotation_from_quaternion(q), R, atol=1e-12)
    assert np.allclose(se3.rotation_from_quaternion(2.5 * q), R, atol=1e-12)
    # The single-matrix path (one pose per message in the nodes) agrees with the batch one.
    single = np.stack([se3.quaternion_from_rotation(Ri) for Ri in R])
    same = np.minimum(np.abs(single - q).max(axis=1), np.abs(single + q).max(axis=1))
    assert same.max() < 1e-12
