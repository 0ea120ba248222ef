import numpy as np
import pytest

from rbot.errors import InputError
from rbot.viewsphere import look_at_rotation, view_directions, view_pose


@pytest.mark.parametrize("n", [0, 1, 2, 3, 4])
def test_view_count_and_unit(n):
    d = view_directions(n)
    assert d.shape == (10 * 4**n + 2, 3)
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)


def test_even_coverage():
    d = view_directions(4)
    rng = np.random.default_rng(0)
    probe = rng.normal(size=(20000, 3))
    probe /= np.linalg.norm(probe, axis=1, keepdims=True)
    worst = np.degrees(np.arccos(np.clip((probe @ d.T).max(axis=1), -1, 1))).max()
    assert worst < 3.0  # neighbouring views ~4 deg apart: no direction further than ~2.3 deg from a view
    # and no two views coincide
    nn = np.sort(d @ d.T, axis=1)[:, -2]
    assert np.degrees(np.arccos(nn)).min() > 2.0


def test_deterministic_order():
    assert np.array_equal(view_directions(3), view_directions(3))


def test_look_at_and_fallback():
    for p in list(view_directions(2)) + [np.array([0.0, 1.0, 0.0]), np.array([0.0, -1.0, 0.0])]:
        R = look_at_rotation(p)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(R), 1.0)
        assert np.allclose(R[:, 2], -p)
        T = view_pose(p, 0.8)
        assert np.allclose(T[:3, 3], [0.0, 0.0, 0.8])  # body origin straight ahead at 0.8 m


def test_bad_n():
    with pytest.raises(InputError):
        view_directions(-1)


def test_look_at_rotations_batch():
    """The batch version (template generation) gives rotations looking at the origin with
    DOWN_REFERENCE as image down, also for views along DOWN_REFERENCE (the fallback)."""
    from rbot.viewsphere import DOWN_REFERENCE, look_at_rotations

    d = np.vstack([view_directions(2), [[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]])
    R = look_at_rotations(d)
    for p, Rk in zip(d, R):
        assert np.allclose(Rk.T @ Rk, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(Rk), 1.0)
        assert np.allclose(Rk[:, 2], -p)  # the camera looks at the body origin
        if abs(p @ DOWN_REFERENCE) < 0.999:
            assert Rk[:, 1] @ DOWN_REFERENCE > 0  # image down is the reference's side
