import numpy as np
import pytest

from rbot.errors import InputError
from rbot.geometry import (
    body_update,
    check_pose,
    exp_se3,
    exp_so3,
    invert,
    log_se3,
    log_so3,
    orthonormalize,
    rotation_angle,
)


def test_exp_log_so3_round_trip(rng):
    for _ in range(200):
        w = rng.normal(size=3)
        w *= rng.uniform(0, np.pi - 1e-3) / np.linalg.norm(w)
        R = exp_so3(w)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(R), 1.0)
        assert np.allclose(log_so3(R), w, atol=1e-8)


def test_log_so3_near_pi_and_zero():
    for w in (np.array([np.pi - 1e-6, 0, 0]), np.array([0, 0, 1e-12]), np.array([0.0, 0.0, 0.0])):
        assert np.allclose(exp_so3(log_so3(exp_so3(w))), exp_so3(w), atol=1e-6)


def test_exp_log_se3_round_trip_and_inverse(rng):
    for _ in range(100):
        xi = np.concatenate([rng.normal(size=3) * 0.8, rng.normal(size=3)])
        T = exp_se3(xi)
        assert np.allclose(log_se3(T), xi, atol=1e-8)
        assert np.allclose(invert(T), np.linalg.inv(T), atol=1e-12)
        assert np.allclose(invert(T) @ T, np.eye(4), atol=1e-12)


def test_body_update_is_rotation_after_translation():
    w, tau = np.array([0.0, 0.0, np.pi / 2]), np.array([1.0, 0.0, 0.0])
    D = body_update(w, tau)
    # X -> R (X + tau): the origin goes to R tau = (0, 1, 0)
    assert np.allclose(D @ [0, 0, 0, 1], [0, 1, 0, 1], atol=1e-12)


def test_rotation_angle():
    assert np.isclose(rotation_angle(exp_so3([0, 0.3, 0])), 0.3)


@pytest.mark.parametrize("bad, match", [
    (np.eye(3), "4x4"),
    (np.eye(4, dtype=int), "float"),
    (np.full((4, 4), np.nan), "NaN"),
    (np.diag([2.0, 1, 1, 1]), "orthonormal"),
    (np.diag([-1.0, 1, 1, 1]), "det -1"),
    (np.vstack([np.eye(4)[:3], [1, 0, 0, 1]]).astype(float), "bottom row"),
])
def test_check_pose_rejects(bad, match):
    with pytest.raises(InputError, match=match):
        check_pose(bad)


def test_check_pose_returns_float64_copy():
    T = np.eye(4, dtype=np.float32)
    out = check_pose(T)
    assert out.dtype == np.float64 and out is not T


def test_orthonormalize(rng):
    R = exp_so3(rng.normal(size=3)) + 1e-4 * rng.normal(size=(3, 3))
    Q = orthonormalize(R)
    assert np.allclose(Q.T @ Q, np.eye(3), atol=1e-12) and np.linalg.det(Q) > 0
