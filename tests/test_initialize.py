"""Starting from a 2D box instead of a pose (Tracker.initialize, rbot.initialize)."""
import numpy as np
import pytest
from conftest import requires_render

from rbot import RBOT_INTRINSICS, Tracker, TrackerConfig
from rbot.bench.metrics import pose_errors
from rbot.config import TRACK_DEFAULTS
from rbot.errors import InputError
from rbot.initialize import MIN_BOX_CONTRAST, box_colour_model
from rbot.method import Projection

CAM = RBOT_INTRINSICS


def _box(t, T, grow=0.1):
    p = Projection(t, T, 200, CAM)
    c = p.center[p.ok]
    x, y, w, h = c[:, 0].min(), c[:, 1].min(), np.ptp(c[:, 0]), np.ptp(c[:, 1])
    return (x - 0.5 * grow * w, y - 0.5 * grow * h, (1 + grow) * w, (1 + grow) * h)


@requires_render
def test_initialize_from_the_true_box_finds_the_pose(scene):
    """The drill's projected box grown by 10 %, no pose: the pose is found to 5 mm / 3 deg (templates
    of 642 views here), the tracker is reset there and tracks the next frame without being lost."""
    _, t, T, img = scene
    tr = Tracker(t, CAM, TrackerConfig().with_values({**TRACK_DEFAULTS}))
    r = tr.initialize(img, _box(t, T))
    assert r.found and r.confidence > 0.8 and r.box_confidence * r.box_separability >= MIN_BOX_CONTRAST
    e_t, e_r = pose_errors(r.T_camera_body, T)
    assert e_t < 0.005 and e_r < 3.0, (e_t, e_r)
    assert r.candidates[0].T_camera_body is not None and len(r.candidates) >= 1
    assert np.array_equal(tr.last_good_pose, r.T_camera_body)
    nxt = tr.track(img, r.T_camera_body)
    assert not nxt.lost and pose_errors(nxt.T_camera_body, T)[0] < 0.005


@requires_render
def test_candidates_are_ranked_by_both_colour_models(scene):
    """Best first by the mean of each candidate's confidence (its own colour model) and its contrast
    under the box's colour model, not clipped; box_confidence is the clipped one, in [0, 1]."""
    _, t, T, img = scene
    tr = Tracker(t, CAM, TrackerConfig().with_values({**TRACK_DEFAULTS}))
    box = _box(t, T)
    r = tr.initialize(img, box, n_candidates=6)
    assert r.found and len(r.candidates) >= 2 and 0.0 <= r.box_confidence <= 1.0
    model = box_colour_model(img, box, tr.config.histograms.n_bins)
    sep = max(model.separability(), 0.05)
    rank = [0.5 * (c.confidence + tr.backend.score(tr.method, model, img, c.T_camera_body)[2] / sep)
            for c in r.candidates]
    assert rank == sorted(rank, reverse=True), rank
    assert r.alternatives == [] or all(rank[0] - rank[r.candidates.index(a)] <= 0.05 for a in r.alternatives)


@requires_render
def test_a_box_partly_outside_the_image(scene):
    """A box reaching past the image border is accepted (the size along the cut axis is not used)."""
    _, t, T, img = scene
    x, y, w, h = _box(t, T)
    tr = Tracker(t, CAM, TrackerConfig().with_values({**TRACK_DEFAULTS}))
    r = tr.initialize(img, (x, y, w, h + 2000.0), distance=float(T[2, 3]))  # extends far below the image
    assert r.found
    e_t, e_r = pose_errors(r.T_camera_body, T)
    assert e_t < 0.01 and e_r < 3.0, (e_t, e_r)


@requires_render
def test_a_box_with_nothing_in_it_is_not_found(scene):
    """An empty corner of the photograph: a clear 'not found', no pose, the tracker forgets everything."""
    _, t, T, img = scene
    tr = Tracker(t, CAM, TrackerConfig().with_values({**TRACK_DEFAULTS}))
    tr.reset(img, T)
    r = tr.initialize(img, (5.0, 5.0, 90.0, 70.0))
    assert not r.found and r.T_camera_body is None and tr.last_good_pose is None
    assert r.box_confidence * r.box_separability < MIN_BOX_CONTRAST


def test_bad_initialize_arguments(templates_cache):
    _, t = templates_cache("drill")
    tr = Tracker(t, CAM, TrackerConfig())
    img = np.zeros((CAM.height, CAM.width, 3), np.uint8)
    for box, msg in (((1, 2, 3), "x, y, w, h"), ((10, 10, 2, 2), "at least 4"), ((900, 10, 20, 20), "outside")):
        with pytest.raises(InputError, match=msg):
            tr.initialize(img, box)
    for d in (-1.0, 0.0, float("nan"), "1", True):
        with pytest.raises(InputError, match="distance"):
            tr.initialize(img, (100, 100, 80, 80), distance=d)
    with pytest.raises(InputError, match="uint8"):
        tr.initialize(img.astype(np.float32), (100, 100, 80, 80))
