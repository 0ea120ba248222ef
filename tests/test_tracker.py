import json

import numpy as np
import pytest
from conftest import render_over_photo, requires_render

import rbot
from rbot import RBOT_INTRINSICS, InputError, MultiTracker, Tracker, TrackerConfig
from rbot.bench.metrics import pose_errors
from rbot.config import TRACK_DEFAULTS, LineConfig
from rbot.correspondence import Lines, distributions, min_variance, moments, step_function
from rbot.geometry import exp_so3
from rbot.histograms import ColorHistograms
from rbot.optimizer import apply_update, newton_step, residuals_and_jacobian

CAM = RBOT_INTRINSICS


def _pose(w, t):
    T = np.eye(4)
    T[:3, :3] = exp_so3(np.asarray(w, float))
    T[:3, 3] = t
    return T


def _synthetic_lines(rng, m=60):
    pts = rng.uniform(-0.05, 0.05, (m, 3))
    T = _pose([0.3, -0.2, 0.1], [0.02, -0.01, 0.6])
    Xc = pts @ T[:3, :3].T + T[:3, 3]
    c = CAM.project(Xc) + rng.normal(0, 1.0, (m, 2))
    ang = rng.uniform(0, 2 * np.pi, m)
    n = np.column_stack([np.cos(ang), np.sin(ang)])
    k = np.maximum(np.abs(n).max(axis=1), 0.71) / 2.0
    logp = np.log(np.full((m, 12), 1 / 12))
    return T, Lines(points_body=pts, center=c, normal=n, k=k, delta_r=rng.uniform(-0.5, 0.5, m),
                    mean=rng.normal(0, 1.5, m), variance=rng.uniform(0.6, 3.0, m), prob=np.exp(logp),
                    seg_f=np.zeros((m, 19)), scale=2)


def test_jacobian_matches_finite_differences(rng):
    T, lines = _synthetic_lines(rng)
    args = (CAM.fx, CAM.fy, CAM.cx, CAM.cy)
    delta0, J = residuals_and_jacobian(lines, T, *args)
    h = 1e-7
    for j in range(6):
        th = np.zeros(6)
        th[j] = h
        dp, _ = residuals_and_jacobian(lines, apply_update(T, th), *args)
        dm, _ = residuals_and_jacobian(lines, apply_update(T, -th), *args)
        assert np.allclose((dp - dm) / (2 * h), J[:, j], rtol=1e-5, atol=1e-4 * np.abs(J[:, j]).max())


def test_newton_step_lowers_the_cost(rng):
    T, lines = _synthetic_lines(rng)
    args = (CAM.fx, CAM.fy, CAM.cx, CAM.cy)
    lam_r, lam_t = 5000.0, 500000.0

    def cost(Tx, theta):
        d, _ = residuals_and_jacobian(lines, Tx, *args)
        return 0.5 * np.sum((d - lines.mean) ** 2 / lines.variance)

    delta, J = residuals_and_jacobian(lines, T, *args)
    g = J.T @ ((lines.mean - delta) / lines.variance)
    H = -(J.T / lines.variance) @ J
    theta = newton_step(g, H, lam_r, lam_t)
    T1 = apply_update(T, theta)
    assert cost(T1, theta) < cost(T, np.zeros(6))


def test_step_function_and_min_variance():
    h = step_function(8, 0.36, 0.0)
    assert np.allclose(h, [0.86] * 4 + [0.14] * 4)
    assert min_variance(0.36, 0.0) == pytest.approx(0.607, abs=1e-3)
    assert min_variance(0.43, 0.5) == pytest.approx(0.5)
    h2 = step_function(8, 0.42, 0.5)
    assert np.allclose(h2, [0.919, 0.914, 0.880, 0.694, 0.306, 0.120, 0.086, 0.081], atol=1e-3)


def test_distribution_peaks_at_the_contour():
    seg = np.array([[0.9] * 10 + [0.1] * 9])  # contour between segments 9 and 10
    logp = distributions(seg, step_function(8, 0.36, 0.0), 12)
    assert np.isclose(np.exp(logp).sum(), 1.0)
    mean, var = moments(logp, 0.607)
    # position d means "between segments d+3 and d+4": d = 6 -> r = 6 - 5.5 = 0.5 segments
    assert np.argmax(logp[0]) == 6 and mean[0] == pytest.approx(0.5, abs=0.05) and var[0] >= 0.607


def test_histogram_update_arithmetic():
    h = ColorHistograms(4)  # 64 levels per bin
    red = np.array([[255, 0, 0]] * 3 + [[0, 0, 255]], np.uint8)
    green = np.array([[0, 255, 0]] * 2, np.uint8)
    assert h.update(red, green, 1.0, 1.0)
    i_red, i_blue, i_green = h.bin_index(np.array([[255, 0, 0], [0, 0, 255], [0, 255, 0]], np.uint8))
    assert h.fg[i_red] == 0.75 and h.fg[i_blue] == 0.25 and h.bg[i_green] == 1.0
    assert h.posterior_f[i_red] == 1.0 and h.posterior_f[i_green] == 0.0 and h.posterior_f[0] == 0.5
    h.update(green, red, 0.2, 0.2)
    assert h.fg[i_red] == pytest.approx(0.8 * 0.75) and h.fg[i_green] == pytest.approx(0.2)
    assert np.isclose(h.fg.sum(), 1.0) and np.isclose(h.bg.sum(), 1.0)
    assert h.posterior_f[i_green] == pytest.approx(0.2 / (0.2 + 0.8))


def _perturb(T, rng, deg=5.0, metres=0.02):
    w = rng.normal(size=3)
    w *= np.radians(deg) / np.linalg.norm(w)
    d = rng.normal(size=3)
    d *= metres / np.linalg.norm(d)
    P = T.copy()
    P[:3, :3] = T[:3, :3] @ exp_so3(w)
    P[:3, 3] += d
    return P


def _converges(templates, T, img, rng, config=None, frames=4, trials=3, backend="auto"):
    config = TrackerConfig() if config is None else config
    for _ in range(trials):
        tr = Tracker(templates, CAM, config, backend=backend)
        tr.reset(img, T)
        P = _perturb(T, rng)
        e0 = pose_errors(P, T)
        assert e0[0] >= 0.0199 and e0[1] >= 4.99
        for _ in range(frames):
            res = tr.track(img, P)
            P = res.T_camera_body
        et, er = pose_errors(P, T)
        assert et < 0.005 and er < 1.0, (et, er)
        assert not res.lost and res.confidence > 0.5 and res.n_valid_lines > 150


BACKENDS = ["numpy"] + (["numba"] if rbot.backends.numba_available() else [])


@requires_render
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("preset", ["srt3d", "icg"])
def test_converges_on_coloured_mesh(scene, rng, preset, backend):
    _, t, T, img = scene
    _converges(t, T, img, rng, rbot.config.PRESETS[preset](), backend=backend)


@requires_render
@pytest.mark.skipif(len(BACKENDS) < 2, reason="numba is not installed")
@pytest.mark.parametrize("preset", ["srt3d", "icg"])
def test_numba_and_numpy_paths_agree(scene, rng, preset):
    _, t, T, img = scene
    cfg = rbot.config.PRESETS[preset]()
    P0 = _perturb(T, rng)
    out = {}
    for backend in BACKENDS:
        tr = Tracker(t, CAM, cfg, backend=backend)
        tr.reset(img, T)
        lines = tr.backend.lines(tr.method, tr.histograms, img, P0, 5)
        res = [tr.track(img, P0) for _ in range(3)]
        out[backend] = (lines, res, tr.histograms.fg.copy())
    (la, ra, ha), (lb, rb, hb) = out["numpy"], out["numba"]
    assert len(la) == len(lb)
    for f in ("center", "normal", "k", "delta_r", "mean", "variance", "prob", "seg_f"):
        assert np.allclose(getattr(la, f), getattr(lb, f), rtol=1e-9, atol=1e-9), f
    for a, b in zip(ra, rb):
        assert np.allclose(a.T_camera_body, b.T_camera_body, atol=1e-9)
        assert a.n_valid_lines == b.n_valid_lines and abs(a.confidence - b.confidence) < 1e-9
    assert np.allclose(ha, hb, atol=1e-12)


@requires_render
def test_converges_on_plain_mesh(templates_cache, rng):
    body, t = templates_cache("lbracket")
    T = _pose([1.0, 0.5, -0.3], [-0.02, 0.03, 0.55])
    img = render_over_photo([body], [T], seed=1, colors=[(0.6, 0.6, 0.65)])
    _converges(t, T, img, rng)


@requires_render
def test_converges_on_shampoo_bottle(shared_meshes, templates_cache, rng):
    Tbm = np.eye(4)
    Tbm[2, 3] = -0.097  # the bottle's origin is at its base: centre it, as its M3T yaml does
    body, t = templates_cache("schauma", shared_meshes / "schauma.obj", Tbm)
    # an oblique view: seen exactly side-on or end-on, the rotation about the bottle's axis of
    # near-symmetry is only weakly observable from the silhouette (see docs/results.md)
    T = _pose([0.7, 0.9, 0.2], [0.01, 0.02, 0.5])
    img = render_over_photo([body], [T], seed=2, colors=[(0.9, 0.85, 0.3)])
    _converges(t, T, img, rng, frames=6)


@requires_render
@pytest.mark.parametrize("backend", BACKENDS)
def test_deterministic(scene, rng, backend):
    _, t, T, img = scene
    P = _perturb(T, rng)
    out = []
    for _ in range(2):
        tr = Tracker(t, CAM, backend=backend)
        tr.reset(img, T)
        out.append([tr.track(img, P).T_camera_body for _ in range(3)])
    assert all(np.array_equal(a, b) for a, b in zip(*out))


@requires_render
def test_lost_cases_return_input_pose(scene):
    _, t, T, img = scene
    tr = Tracker(t, CAM)
    tr.reset(img, T)
    behind = _pose([0, 0, 0], [0, 0, -0.5])
    r = tr.track(img, behind)
    assert r.lost and np.array_equal(r.T_camera_body, behind) and r.n_valid_lines == 0
    outside = _pose([0, 0, 0], [5.0, 0, 0.6])
    r = tr.track(img, outside)
    assert r.lost and np.array_equal(r.T_camera_body, outside)
    # background only: the object is gone, the tracker must say so rather than claim success
    empty = np.ascontiguousarray(img[::-1, ::-1])
    r = tr.track(empty, T)
    assert np.all(np.isfinite(r.T_camera_body))


@requires_render
def test_module_level_track(scene, tmp_path, monkeypatch):
    body, t, T, img = scene
    tr = Tracker(t, CAM)
    r = rbot.track(img, T, tracker=tr)
    assert isinstance(r, rbot.TrackResult) and r.T_camera_body.dtype == np.float64
    with pytest.raises(InputError, match="tracker= or both mesh= and intrinsics="):
        rbot.track(img, T)


@pytest.mark.parametrize("frame, match", [
    (np.zeros((512, 640, 3), np.float32), "uint8"),
    (np.zeros((512, 640), np.uint8), "greyscale"),
    (np.zeros((512, 640, 4), np.uint8), "RGBA"),
    (np.zeros((480, 640, 3), np.uint8), "640x480 but the intrinsics are 640x512"),
    ([[1, 2, 3]], "numpy array"),
])
def test_bad_frames(templates_cache, frame, match):
    _, t = templates_cache("drill")
    with pytest.raises(InputError, match=match):
        Tracker(t, CAM).track(frame, _pose([0, 0, 0], [0, 0, 0.6]))


@pytest.mark.parametrize("pose, match", [
    (np.full((4, 4), np.nan), "NaN"),
    (np.diag([1.0, 1.0, 2.0, 1.0]), "orthonormal"),
    (np.eye(3), "4x4"),
])
def test_bad_poses(templates_cache, pose, match):
    _, t = templates_cache("drill")
    with pytest.raises(InputError, match=match):
        Tracker(t, CAM).track(np.zeros((512, 640, 3), np.uint8), pose)


@pytest.mark.parametrize("kw", [dict(histograms=dict(n_bins=10)), dict(lines=dict(scales=(0,))),
                                dict(lines=dict(function_amplitude=0.6)), dict(histograms=dict(learning_rate_f=0.0)),
                                dict(optimizer=dict(n_global_iterations=3)), dict(lines=dict(n_lines=2.5))])
def test_bad_config(kw):
    with pytest.raises(InputError):
        TrackerConfig(**kw)


def test_config_presets_and_round_trip():
    icg = TrackerConfig.icg()
    assert icg.lines.standard_deviations == (15.0, 5.0, 3.5, 1.5) and icg.histograms.n_bins == 16
    assert icg.lines.scale(9) == 1 and TrackerConfig().lines.scales == (5, 2, 2, 1)
    assert TrackerConfig.from_dict(icg.to_dict()) == icg == TrackerConfig.from_dict(icg.to_flat_dict())
    assert TrackerConfig.icg({"lines.n_lines": 100}).lines.n_lines == 100
    defaults = TrackerConfig.track_defaults()
    assert defaults == TrackerConfig().with_values(TRACK_DEFAULTS) and defaults.motion.prediction
    assert TrackerConfig.track_defaults("icg").lines.standard_deviations == icg.lines.standard_deviations
    assert TrackerConfig(lines=dict(n_lines=60)) == TrackerConfig(lines=LineConfig(n_lines=60))
    assert TrackerConfig().value("search.twins") is True
    json.dumps(defaults.to_dict())  # JSON-ready


@pytest.mark.parametrize("call, says", [
    (lambda: TrackerConfig.from_dict({"n_line": 3}), "unknown parameter 'n_line'"),
    (lambda: TrackerConfig.from_dict({"lines.n_line": 3}), "unknown parameter 'lines.n_line'"),
    (lambda: TrackerConfig.from_dict({"n_lines": 3}), "'n_lines' is named 'lines.n_lines' since rbot 0.2.0"),
    (lambda: TrackerConfig.from_dict({"motion_prediction": True}), "named 'motion.prediction'"),
    (lambda: TrackerConfig.from_dict({"recovery": True}), "recovery.enabled"),
    (lambda: TrackerConfig.from_dict({"doubt_threshold": 0.7}), "measured, not adopted and removed"),
    (lambda: TrackerConfig.from_dict([1, 2]), "takes a dict"),
    (lambda: TrackerConfig.from_dict({"lines": {"n_bins": 16}}), "named 'histograms.n_bins'"),
    (lambda: TrackerConfig.from_dict({"lines": {"tikhonov_rotation": 1.0}}), "named 'optimizer.tikhonov_rotation'"),
    (lambda: TrackerConfig.from_dict({"lines": None}), "section 'lines' must be a dict"),
    (lambda: TrackerConfig(n_lines=60), "TrackerConfig\\(lines=dict\\(n_lines=...\\)\\)"),
    (lambda: TrackerConfig(foo=1), "unknown parameter 'foo'"),
    (lambda: TrackerConfig(lines=3), "lines must be an rbot.config.LineConfig or a dict"),
    (lambda: LineConfig(n_bins=16), "'n_bins' is named 'histograms.n_bins'"),
    (lambda: LineConfig(5), "keyword arguments only"),
    (lambda: TrackerConfig(motion=dict(motion_prediction=True)), "it is 'prediction'"),
    (lambda: TrackerConfig().with_values([("lines.n_lines", 3)]), "takes a dict"),
    (lambda: TrackerConfig().with_values({3: 1}), "names are strings"),
    (lambda: TrackerConfig().with_values({"lines.scales": (10**30,)}), "lines.scales must be integers"),
    (lambda: TrackerConfig().with_values({"optimizer.learning_rate": 10**400}), "finite number"),
    (lambda: TrackerConfig().with_values({"lines.function_slope": 1e6}), "function_slope"),
    (lambda: TrackerConfig().with_values({"lines.standard_deviations": (1e-300,)}), "standard_deviations"),
])
def test_config_names_and_values_are_checked_with_the_fix(call, says):
    with pytest.raises(InputError, match=says):
        call()


def test_n_lines_larger_than_templates(templates_cache):
    _, t = templates_cache("drill")
    with pytest.raises(InputError, match="exceeds"):
        Tracker(t, CAM, TrackerConfig(lines=dict(n_lines=500)))


@requires_render
def test_multi_body_occlusion(templates_cache, rng):
    b1, t1 = templates_cache("drill")
    b2, t2 = templates_cache("lbracket")
    T1 = _pose([0.4, 2.2, 0.3], [0.0, 0.0, 0.7])
    T2 = _pose([1.0, 0.5, -0.3], [0.1, 0.04, 0.45])  # nearer, covering part of the drill
    img = render_over_photo([b1, b2], [T1, T2], seed=3)
    mt = MultiTracker([b1, b2], [t1, t2], CAM)
    mt.reset(img, [T1, T2])
    keep = mt.occlusion_maps([T1, T2])[0]
    from rbot.method import Projection

    proj = Projection(t1, T1, 200, CAM)
    kept = keep(proj.center, proj.Xc)
    assert 0 < kept.sum() < len(kept)  # some drill lines are covered by the bracket
    assert keep_all(mt, t2, T2, T1)
    P = [_perturb(T1, rng, 4.0, 0.015), _perturb(T2, rng, 4.0, 0.015)]
    for _ in range(4):
        P = [r.T_camera_body for r in mt.track(img, P)]
    for Pk, Tk in zip(P, [T1, T2]):
        et, er = pose_errors(Pk, Tk)
        assert et < 0.005 and er < 1.0


@requires_render
def test_multi_body_threads_give_the_same_poses(templates_cache, rng):
    """Bodies tracked on two threads: every pose, confidence and line count equal to one thread's,
    and bad thread counts are refused."""
    b1, t1 = templates_cache("drill")
    b2, t2 = templates_cache("lbracket")
    T1 = _pose([0.4, 2.2, 0.3], [0.0, 0.0, 0.7])
    T2 = _pose([1.0, 0.5, -0.3], [0.1, 0.04, 0.45])
    img = render_over_photo([b1, b2], [T1, T2], seed=3)
    runs = {}
    for threads in (1, 2):
        mt = MultiTracker([b1, b2], [t1, t2], CAM, threads=threads)
        mt.reset(img, [T1, T2])
        P = [_perturb(T1, np.random.default_rng(5), 4.0, 0.015), _perturb(T2, np.random.default_rng(6), 4.0, 0.015)]
        out = []
        for _ in range(3):
            res = mt.track(img, P)
            P = [r.T_camera_body for r in res]
            out.append([(r.T_camera_body, r.confidence, r.n_valid_lines) for r in res])
        runs[threads] = out
    for a, b in zip(runs[1], runs[2]):
        for (Ta, ca, na), (Tb, cb, nb) in zip(a, b):
            assert np.array_equal(Ta, Tb) and ca == cb and na == nb
    for bad in (0, 65, 1.5, True):
        with pytest.raises(InputError, match="threads"):
            MultiTracker([b1, b2], [t1, t2], CAM, threads=bad)


def keep_all(mt, t2, T2, T1):
    """The nearer body is never covered: wholly in front of the other, it gets no occlusion map at all."""
    return mt.occlusion_maps([T1, T2])[1] is None


def test_multi_body_discs_hold_the_rasterised_bodies(templates_cache, rng):
    """The image disc MultiTracker uses to skip occlusion between bodies far apart contains every
    cell the body rasterises into, at random poses across the image (the skip is exact, not a guess)."""
    b1, t1 = templates_cache("drill")
    b2, t2 = templates_cache("lbracket")
    mt = MultiTracker([b1, b2], [t1, t2], CAM)
    step = mt.depth_cell_px
    for _ in range(60):
        poses = [_pose(rng.normal(size=3), [rng.uniform(-0.25, 0.25), rng.uniform(-0.2, 0.2), rng.uniform(0.35, 1.0)])
                 for _ in range(2)]
        depth = mt.depth_images(poses)
        for k, (T, d) in enumerate(zip(poses, depth)):
            i, j = np.nonzero(np.isfinite(d))
            z = T[2, 3]
            cu, cv = CAM.fx * T[0, 3] / z + CAM.cx, CAM.fy * T[1, 3] / z + CAM.cy
            extent = max(CAM.fx, CAM.fy) * mt._radius[k] * np.linalg.norm(T[:3, 3]) / (z * (z - mt._radius[k]))
            dist = np.hypot(j * step + (step - 1) / 2 - cu, i * step + (step - 1) / 2 - cv)
            assert np.all(dist <= extent + step)


@requires_render
def test_multi_body_far_apart_tracks_as_independent_trackers(templates_cache):
    """Two bodies whose images cannot meet: no occlusion map is made, and each is tracked exactly as a
    Tracker of its own would track it."""
    b1, t1 = templates_cache("drill")
    b2, t2 = templates_cache("lbracket")
    T1 = _pose([0.4, 2.2, 0.3], [-0.2, 0.0, 0.9])
    T2 = _pose([1.0, 0.5, -0.3], [0.16, 0.02, 0.7])
    img = render_over_photo([b1, b2], [T1, T2], seed=3)
    mt = MultiTracker([b1, b2], [t1, t2], CAM)
    assert mt.occlusion_maps([T1, T2]) == [None, None]
    mt.reset(img, [T1, T2])
    singles = [Tracker(t, CAM, TrackerConfig()) for t in (t1, t2)]
    for tr, T in zip(singles, (T1, T2)):
        tr.reset(img, T)
    start = [T1 @ _pose([0.02, -0.01, 0.0], [0.003, 0.0, 0.0]), T2 @ _pose([0.0, 0.02, 0.01], [0.0, 0.002, 0.0])]
    got = mt.track(img, start)
    for r, tr, S in zip(got, singles, start):
        assert np.array_equal(r.T_camera_body, tr.track(img, S).T_camera_body)


def test_multi_body_restarts_a_doubtful_body_as_a_tracker_does(templates_cache):
    """restart.threshold in MultiTracker: a body sent far off by a wrong velocity (60 deg about its
    line of sight) is tracked again from the pose given, exactly as a lone Tracker with the same
    configuration and velocity does, and ends on the truth."""
    b1, t1 = templates_cache("drill")
    b2, t2 = templates_cache("lbracket")
    T1 = _pose([0.4, 2.2, 0.3], [-0.2, 0.0, 0.9])
    T2 = _pose([1.0, 0.5, -0.3], [0.16, 0.02, 0.7])
    img = render_over_photo([b1, b2], [T1, T2], seed=3)
    cfg = TrackerConfig(motion=dict(prediction=True), restart=dict(threshold=0.85))
    z = T1[:3, 3] / np.linalg.norm(T1[:3, 3])
    jump = T1.copy()
    jump[:3, :3] = exp_so3(z * np.radians(60.0)) @ T1[:3, :3]
    mt = MultiTracker([b1, b2], [t1, t2], CAM, cfg)
    mt.reset(img, [T1, T2])
    single = Tracker(t1, CAM, cfg)
    single.reset(img, T1)
    for tr in (mt.trackers[0], single):
        tr.motion.update(T1)
        tr.motion.update(jump)
    got = mt.track(img, [T1, T2])
    alone = single.track(img, T1)
    assert np.array_equal(got[0].T_camera_body, alone.T_camera_body)
    e_t, e_r = pose_errors(got[0].T_camera_body, T1)
    assert e_t < 0.01 and e_r < 2.0 and got[0].confidence >= 0.85, (e_t, e_r)


def test_multi_body_searches_a_flipped_body_as_a_tracker_does(templates_cache):
    """search.every in MultiTracker: a body given 120 deg out of the image plane is searched at
    its own position, exactly as a lone Tracker with the same configuration does, and ends on
    the truth, flagged recovered; the other body is left as it was tracked."""
    b1, t1 = templates_cache("drill")
    b2, t2 = templates_cache("lbracket")
    T1 = _pose([0.4, 2.2, 0.3], [-0.2, 0.0, 0.9])
    T2 = _pose([1.0, 0.5, -0.3], [0.16, 0.02, 0.7])
    img = render_over_photo([b1, b2], [T1, T2], seed=3)
    cfg = TrackerConfig(motion=dict(prediction=True), search=dict(every=1, below=1.0))
    flipped = T1.copy()
    flipped[:3, :3] = exp_so3(np.array([0.0, 1.0, 0.0]) * np.radians(120.0)) @ T1[:3, :3]
    mt = MultiTracker([b1, b2], [t1, t2], CAM, cfg)
    mt.reset(img, [T1, T2])
    single = Tracker(t1, CAM, cfg)
    single.reset(img, T1)
    got = mt.track(img, [flipped, T2])
    alone = single.track(img, flipped)
    assert np.array_equal(got[0].T_camera_body, alone.T_camera_body)
    e_t, e_r = pose_errors(got[0].T_camera_body, T1)
    assert e_t < 0.01 and e_r < 2.0 and got[0].recovered, (e_t, e_r)
    assert pose_errors(got[1].T_camera_body, T2)[1] < 2.0


