import numpy as np
import pytest

from rbot.geometry import exp_so3
from rbot.bench.metrics import (add_error, adds_error, opt_auc, pose_errors, rbot_success, rotation_error_deg,
                          translation_error_m)


def _T(w=(0, 0, 0), t=(0, 0, 0)):
    T = np.eye(4)
    T[:3, :3] = exp_so3(np.asarray(w, float))
    T[:3, 3] = t
    return T


def test_errors_hand_computed():
    assert rotation_error_deg(exp_so3([0, 0, np.radians(30)]), np.eye(3)) == pytest.approx(30.0)
    assert translation_error_m([0.03, 0.04, 0], [0, 0, 0]) == pytest.approx(0.05)
    et, er = pose_errors(_T((0.1, 0, 0), (0, 0, 1)), _T((0, 0, 0), (0, 0, 1.01)))
    assert et == pytest.approx(0.01) and er == pytest.approx(np.degrees(0.1))


def test_rbot_success_thresholds():
    gt = _T(t=(0, 0, 0.8))
    assert rbot_success(_T(t=(0.0499, 0, 0.8)), gt)
    assert not rbot_success(_T(t=(0.0501, 0, 0.8)), gt)
    assert rbot_success(_T(w=(np.radians(4.99), 0, 0), t=(0, 0, 0.8)), gt)
    assert not rbot_success(_T(w=(np.radians(5.01), 0, 0), t=(0, 0, 0.8)), gt)
    assert not rbot_success(_T(t=(0.021, 0, 0.8)), gt, 0.02, 2.0)


def test_add_and_adds():
    verts = np.array([[0.1, 0, 0], [-0.1, 0, 0], [0, 0.1, 0], [0, -0.1, 0]])
    gt = _T(t=(0, 0, 1))
    shifted = _T(t=(0.01, 0, 1))
    assert add_error(shifted, gt, verts) == pytest.approx(0.01)
    flipped = _T(w=(0, 0, np.pi), t=(0, 0, 1))  # a symmetric point set rotated by 180 deg
    assert add_error(flipped, gt, verts) == pytest.approx(0.15, abs=0.06)
    assert adds_error(flipped, gt, verts) == pytest.approx(0.0, abs=1e-9)


def test_opt_auc():
    d = 0.1
    assert opt_auc(np.zeros(10), d) == pytest.approx(20.0)
    assert opt_auc(np.full(10, 1.0), d) == pytest.approx(0.0)
    # error of 0.1 d: thresholds (j + 0.5) * 0.0002 >= 0.01 for j >= 50 -> 50 of 100 succeed
    assert opt_auc(np.full(4, 0.01), d) == pytest.approx(10.0)
