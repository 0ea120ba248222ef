import numpy as np
import pytest

from rbot.camera import RBOT_INTRINSICS, Intrinsics
from rbot.errors import InputError


def test_rbot_intrinsics_are_pixel_centre_convention():
    assert RBOT_INTRINSICS.cx == pytest.approx(324.328 - 0.5)
    assert RBOT_INTRINSICS.cy == pytest.approx(257.323 - 0.5)
    assert RBOT_INTRINSICS.shape == (512, 640)


def test_project_and_unproject(rng):
    cam = RBOT_INTRINSICS
    P = np.column_stack([rng.uniform(-0.2, 0.2, 50), rng.uniform(-0.2, 0.2, 50), rng.uniform(0.4, 1.2, 50)])
    uv = cam.project(P)
    assert np.allclose(cam.unproject(uv, P[:, 2]), P)
    # the optical axis hits the principal point
    assert np.allclose(cam.project(np.array([[0.0, 0.0, 1.0]])), [[cam.cx, cam.cy]])


def test_project_jacobian_matches_finite_differences(rng):
    cam = RBOT_INTRINSICS
    P = np.column_stack([rng.uniform(-0.2, 0.2, 20), rng.uniform(-0.2, 0.2, 20), rng.uniform(0.4, 1.2, 20)])
    J = cam.project_jacobian(P)
    h = 1e-6
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        num = (cam.project(P + d) - cam.project(P - d)) / (2 * h)
        assert np.allclose(J[:, :, k], num, rtol=1e-6, atol=1e-4)


def test_scaled_keeps_pixel_centres():
    cam = Intrinsics(100, 100, 49.5, 49.5, 100, 100)  # image centre at 49.5
    half = cam.scaled(0.5)
    assert (half.width, half.height) == (50, 50)
    assert half.cx == pytest.approx(24.5)


@pytest.mark.parametrize("kw", [dict(fx=-1.0), dict(width=0), dict(height=10.5), dict(cx=float("nan"))])
def test_bad_intrinsics(kw):
    base = dict(fx=500.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480)
    base.update(kw)
    with pytest.raises(InputError):
        Intrinsics(**base)


def test_from_K_round_trip():
    K = RBOT_INTRINSICS.K
    assert Intrinsics.from_K(K, 640, 512) == RBOT_INTRINSICS
