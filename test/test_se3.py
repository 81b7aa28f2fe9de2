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


@pytest.mark.parametrize('count', [5, 40])     # the Python-float path, the NumPy path
def test_gram_schmidt_tangent_matches_finite_differences(count):
    rng = np.random.default_rng(2)
    T = _random_transforms(rng, count) + rng.normal(0, 0.1, size=(count, 4, 4))
    dT = rng.normal(size=(count, 4, 4))
    h = 1e-6
    fd = (se3.gram_schmidt(T + h * dT) - se3.gram_schmidt(T - h * dT)) / (2 * h)
    assert np.allclose(se3.gram_schmidt_tangent(T, dT), fd, atol=1e-7)


def test_gram_schmidt_tangent_broadcasts_one_pose_to_its_partials_on_both_paths():
    rng = np.random.default_rng(4)
    T = _random_transforms(rng, 10) + rng.normal(0, 0.1, size=(10, 4, 4))
    dT = rng.normal(size=(10, 3, 4, 4))
    batch = se3.gram_schmidt_tangent(T[:, None], dT)             # 30 directions: NumPy
    assert batch.shape == (10, 3, 4, 4)
    for i in range(10):                                          # 3 directions: floats
        one = se3.gram_schmidt_tangent(T[i:i + 1, None], dT[i:i + 1])
        assert np.allclose(one[0], batch[i], atol=1e-13)


@pytest.mark.parametrize('scale', [0.0, 1e-9, 1e-4, 1e-3, 0.1, 1.0, 3.0])
def test_exp_twist_is_the_matrix_exponential(scale):
    from scipy.linalg import expm
    rng = np.random.default_rng(5)
    for _ in range(20):
        twist = rng.normal(size=6) * scale
        w, v = twist[:3], twist[3:]
        xi = np.zeros((4, 4))
        xi[:3, :3] = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]]
        xi[:3, 3] = v
        assert np.allclose(se3.exp_twist(twist), expm(xi), rtol=0.0, atol=1e-12)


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


@pytest.mark.parametrize('shape', [(4, 4), (1, 4, 4), (2, 1, 4, 4), (3, 1, 4, 4), (8, 4, 4)])
def test_gram_schmidt_of_a_few_transforms_equals_the_batch_path(shape, monkeypatch):
    # Up to _FEW_TRANSFORMS transforms (one configuration's chain outputs) loop in Python
    # floats; the same arithmetic in the same order as the vectorised path: equal bits.
    noisy = np.random.default_rng(5).normal(size=shape)
    few = se3.gram_schmidt(noisy)
    monkeypatch.setattr(se3, '_FEW_TRANSFORMS', 0)
    np.testing.assert_array_equal(few, se3.gram_schmidt(noisy))


def test_gram_schmidt_of_a_zero_column_is_nan_not_an_exception():
    T = np.zeros((1, 4, 4))
    with np.errstate(all='ignore'):
        out = se3.gram_schmidt(T)
    assert out.shape == (1, 4, 4) and np.isnan(out[0, :3, :3]).all()


def test_one_pose_in_python_floats_equals_the_numpy_conversions():
    T = _random_transforms(np.random.default_rng(6), 30)
    for Ti in T:
        position, quat = se3.pose_from_matrix(Ti[None])
        np.testing.assert_allclose(se3.quaternion_of_rows(Ti.tolist()), quat[0], atol=1e-15)
        np.testing.assert_allclose(se3.matrix_of_pose_floats(position[0], 3.0 * quat[0]), Ti,
                                   atol=1e-15)


def test_rigid_product_is_the_composed_gram_schmidt_of_the_tops():
    # A joint state's answer: the chains' raw outputs (top 3x4 rows, noisy), each
    # orthonormalised, then composed, in Python floats; as the batch path does it.
    noisy = np.random.default_rng(7).normal(size=(3, 4, 4))
    expected = se3.gram_schmidt(noisy)
    expected = expected[0] @ expected[1] @ expected[2]
    np.testing.assert_allclose(se3.rigid_product(noisy.reshape(3, 16)[:, :12].tolist()),
                               expected, rtol=0, atol=1e-14)
    with pytest.raises(ZeroDivisionError):
        se3.rigid_product([[0.0] * 12])
