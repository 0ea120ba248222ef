"""Occlusion between bodies from a rasterised coarse depth image (rbot.occlusion)."""
import numpy as np
import pytest
from conftest import requires_render
from test_tracker import _pose

from rbot import RBOT_INTRINSICS, MultiTracker, TrackerConfig
from rbot.backends import make_backend, numba_available
from rbot.errors import InputError
from rbot.occlusion import OcclusionMap, front_faces_suffice, grid_shape

CAM = RBOT_INTRINSICS


def _embree_depth(mesh, T, step):
    """Depth at the cell centres by ray casting (embree): the rasteriser's independent check."""
    h, w = grid_shape(CAM, step)
    jj, ii = np.meshgrid(np.arange(w), np.arange(h))
    u, v = jj * step + (step - 1) / 2.0, ii * step + (step - 1) / 2.0
    d = np.stack([(u - CAM.cx) / CAM.fx, (v - CAM.cy) / CAM.fy, np.ones_like(u)], axis=-1).reshape(-1, 3)
    R, t = T[:3, :3], T[:3, 3]
    origin = -R.T @ t
    dirs = d @ R  # body frame, z-component of d is 1: the hit's camera depth is the ray parameter
    loc, idx, _ = mesh.ray.intersects_location(np.tile(origin, (len(d), 1)), dirs, multiple_hits=True)
    depth = np.full(h * w, np.inf)
    zc = (loc - origin) @ R.T  # camera-frame offsets from the camera centre
    np.minimum.at(depth, idx, zc[:, 2])
    return depth.reshape(h, w)


@pytest.mark.parametrize("name", ["drill", "lbracket", "house"])
def test_rasterised_depth_matches_ray_casting(templates_cache, name):
    body, _ = templates_cache(name)
    mesh = body.merged_mesh()
    V, F = np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)
    T = _pose([0.7, -0.4, 0.2], [0.03, -0.02, 0.5])
    ref = _embree_depth(mesh, T, 4)
    backends = ["numpy"] + (["numba"] if numba_available() else [])
    for b in backends:
        out = np.full(grid_shape(CAM, 4), np.inf)
        make_backend(b).rasterise_depth(V, F, T, CAM, 4, out)
        both = np.isfinite(ref) & np.isfinite(out)
        # coverage equal except on cells whose centre lies on a silhouette edge (<= 1 %)
        assert (np.isfinite(ref) != np.isfinite(out)).mean() < 0.01 and np.isfinite(ref).sum() > 100
        assert np.abs(out[both] - ref[both]).max() < 1e-6
    if numba_available():
        a, c = (np.full(grid_shape(CAM, 4), np.inf) for _ in range(2))
        make_backend("numpy").rasterise_depth(V, F, T, CAM, 4, a)
        make_backend("numba").rasterise_depth(V, F, T, CAM, 4, c)
        assert np.array_equal(np.isfinite(a), np.isfinite(c)) and np.allclose(a[np.isfinite(a)], c[np.isfinite(c)],
                                                                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["drill", "lbracket", "house", "mug"])
def test_front_faces_alone_give_the_same_depth_for_closed_meshes(templates_cache, name):
    """MultiTracker rasterises only the faces turned to the camera of a closed mesh with outward
    faces: the depth image must be the one of all faces (the back faces are hidden)."""
    body, _ = templates_cache(name)
    mesh = body.merged_mesh()
    assert front_faces_suffice(mesh)
    V, F = np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)
    rng = np.random.default_rng(3)
    backends = ["numpy"] + (["numba"] if numba_available() else [])
    for k in range(4):
        T = _pose(rng.normal(0, 1.5, 3), [rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(0.35, 0.7)])
        for b in backends:
            full, front = (np.full(grid_shape(CAM, 4), np.inf) for _ in range(2))
            make_backend(b).rasterise_depth(V, F, T, CAM, 4, full)
            make_backend(b).rasterise_depth(V, F, T, CAM, 4, front, front_only=True)
            assert np.isfinite(full).sum() > 50
            assert np.array_equal(full, front), (name, k, b)
    # an open mesh (one face removed) or one with inward faces is rasterised whole
    open_mesh = mesh.copy()
    open_mesh.update_faces(np.arange(1, len(open_mesh.faces)))
    inward = mesh.copy()
    inward.invert()
    assert not front_faces_suffice(open_mesh) and not front_faces_suffice(inward)
    assert MultiTracker([body, body], [templates_cache(name)[1]] * 2, CAM, TrackerConfig())._closed == [True, True]


def test_occlusion_map_tests_the_centre_and_the_cross():
    depth = np.full((4, 4), np.inf)
    depth[1, 2] = 0.5  # the cell of pixels u 7.5..11.5, v 3.5..7.5 at step 4
    m = OcclusionMap(depth, 4, 3.0)
    center = np.array([[9.0, 5.0], [9.0, 5.0], [13.5, 5.0], [16.0, 5.0], [-30.0, -30.0]])
    z = np.array([0.6, 0.4, 0.6, 0.6, 0.6])
    keep = m(center, np.column_stack([np.zeros(5), np.zeros(5), z]))
    # covered behind; in front is kept; 13.5 - 3 = 10.5 falls in the cell (cross point); 16 - 3 = 13 does not
    assert keep.tolist() == [False, True, False, True, True]


def test_depth_cell_size_is_checked(templates_cache):
    b, t = templates_cache("drill")
    for bad in (0, 33, 2.5, True):
        with pytest.raises(InputError, match="depth_cell_px"):
            MultiTracker([b, b], [t, t], CAM, TrackerConfig(), depth_cell_px=bad)


@requires_render
@pytest.mark.skipif(not numba_available(), reason="numba is not installed")
def test_fused_occluded_loop_agrees_with_the_reference(templates_cache):
    """The compiled loop and final-pose score with the depth image give the numpy reference's pose,
    line count and confidence."""
    from conftest import render_over_photo

    from rbot import Tracker

    b1, t1 = templates_cache("drill")
    b2, _ = templates_cache("lbracket")
    T1 = _pose([0.4, 2.2, 0.3], [0.0, 0.0, 0.7])
    T2 = _pose([1.0, 0.5, -0.3], [0.1, 0.04, 0.45])
    img = render_over_photo([b1, b2], [T1, T2], seed=3)
    mesh = b2.merged_mesh()
    depth = np.full(grid_shape(CAM, 4), np.inf)
    make_backend("numpy").rasterise_depth(np.asarray(mesh.vertices, float), np.asarray(mesh.faces), T2, CAM, 4, depth)
    occ = OcclusionMap(depth, 4, 4.0)
    start = _pose([0.45, 2.15, 0.3], [0.01, 0.005, 0.7])
    poses, scores = {}, {}
    for backend in ("numpy", "numba"):
        tr = Tracker(t1, CAM, TrackerConfig(), backend=backend)
        tr.reset(img, T1)
        tr.occlusion = occ
        poses[backend], _ = tr.iterate(img, start, range(7))
        r, _ = tr.evaluate(img, start, poses[backend], 0)
        scores[backend] = (r.n_valid_lines, r.confidence)
        tr.occlusion = None
        scores[backend + " unoccluded"] = tr.evaluate(img, start, poses[backend], 0)[0].n_valid_lines
    assert np.abs(poses["numpy"] - poses["numba"]).max() < 1e-9
    assert scores["numpy"][0] == scores["numba"][0] < scores["numba unoccluded"]  # the bracket covers lines
    assert abs(scores["numpy"][1] - scores["numba"][1]) < 1e-9
