"""The pose search in an image box (rbot.pose_search): hypotheses, cheap scores, the search."""
import numpy as np
import pytest
from conftest import requires_render

from rbot import RBOT_INTRINSICS, Tracker, TrackerConfig
from rbot.bench.metrics import pose_errors
from rbot.errors import InputError
from rbot.method import Projection
from rbot.pose_search import PoseSearch, check_box, hypotheses_in_box, rotations

CAM = RBOT_INTRINSICS


def _contour_box(t, T):
    p = Projection(t, T, 200, CAM)
    c = p.center[p.ok]
    return (c[:, 0].min(), c[:, 1].min(), np.ptp(c[:, 0]), np.ptp(c[:, 1]))


def test_rotation_grid_is_proper_rotations():
    R = rotations(1, 8)
    assert R.shape == (42 * 8, 3, 3)
    assert np.allclose(np.einsum("kij,kil->kjl", R, R), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)


@requires_render
def test_depth_and_position_from_the_box(scene):
    """At the true rotation, the hypothesis built from the projected contour's box lies within 1 % of
    the true depth and 2 mm of the true position (the extent is that of 128 of the 200 points), on the
    optical axis and off it (where the view seen along the line of sight differs from the one on the axis)."""
    _, t, T, _ = scene
    for shift in ([0.0, 0.0, 0.0], [0.12, 0.05, 0.0], [-0.1, -0.06, 0.3]):
        Tt = T.copy()
        Tt[:3, 3] += shift
        R = Tt[:3, :3][None]
        H = hypotheses_in_box(t, R, _contour_box(t, Tt), CAM, depth_scales=(1.0, 1.2))
        assert abs(H[0, 2, 3] / Tt[2, 3] - 1) < 0.01 and np.linalg.norm(H[0, :2, 3] - Tt[:2, 3]) < 0.002
        assert np.allclose(H[1, :3, 3], 1.2 * H[0, :3, 3]) and np.array_equal(H[0, :3, :3], Tt[:3, :3])


@requires_render
def test_cheap_scores_agree_between_backends(scene):
    _, t, T, img = scene
    scores = {}
    for backend in ("numba", "numpy"):
        tr = Tracker(t, CAM, TrackerConfig(), backend=backend)
        tr.reset(img, T)
        ps = PoseSearch(tr, n_divides=0, n_inplane=4)
        scores[backend] = ps.prescore(img, ps.hypotheses(_contour_box(t, T)))
    assert np.allclose(scores["numba"], scores["numpy"], atol=1e-9)
    assert scores["numba"].max() > 0


@requires_render
def test_search_in_the_true_box_finds_the_pose(scene):
    """With the colour model of the first frame, a search in the body's box (grown 10 %) without any
    pose finds the drill to 5 mm / 2 deg, as the best candidate."""
    _, t, T, img = scene
    tr = Tracker(t, CAM, TrackerConfig(confidence=dict(normalised=True, reference_separability=True)))
    tr.reset(img, T)
    x, y, w, h = _contour_box(t, T)
    cands = PoseSearch(tr).search(img, (x - 0.05 * w, y - 0.05 * h, 1.1 * w, 1.1 * h))
    e_t, e_r = pose_errors(cands[0].T_camera_body, T)
    assert e_t < 0.005 and e_r < 2.0, (e_t, e_r, [c.confidence for c in cands])
    assert cands[0].confidence > 0.8


def test_bad_boxes_are_refused():
    for bad, msg in (((1, 2, 3), "x, y, w, h"), ((0, 0, np.nan, 5), "finite"), ((0, 0, 2, 50), "at least 4"),
                     ((700, 10, 20, 20), "outside"), (("a", 0, 5, 5), "x, y, w, h")):
        with pytest.raises(InputError, match=msg):
            check_box(bad, CAM)
    assert check_box((-10, -10, 50, 50), CAM) == (-10.0, -10.0, 50.0, 50.0)  # partly outside: allowed


