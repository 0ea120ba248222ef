"""Silhouette twins (rbot.twins) and how the search at the track chooses between them."""
import numpy as np
from conftest import ZERO_DEG, render_over_photo, requires_render

from rbot import RBOT_INTRINSICS, Tracker, TrackerConfig
from rbot.bench.metrics import rotation_error_deg
from rbot.geometry import exp_so3
from rbot.pose_search import Candidate
from rbot.twins import contour_distance, silhouette_twins, turned

CAM = RBOT_INTRINSICS
FLIP_X = np.diag([1.0, -1.0, -1.0])  # 180 deg about the body x axis: the line through the mug's handle


def _pose(rotvec, t):
    T = np.eye(4)
    T[:3, :3] = exp_so3(np.asarray(rotvec, dtype=np.float64))
    T[:3, 3] = t
    return T


def test_contour_distance_sees_turns_but_not_the_mug_upside_down(templates_cache):
    """0 for the same pose; the mug upside down about its handle line is as close as a 3 deg turn
    (its silhouette is the same), the drill turned so is far."""
    T = _pose([1.2, 0.3, -0.4], [0.01, 0.0, 0.6])
    small = turned(T, exp_so3(np.radians(3.0) * np.array([0.0, 0.6, 0.8])))
    d = {}
    for name in ("mug", "drill"):
        _, t = templates_cache(name)
        d[name] = (contour_distance(t, CAM, T, T), contour_distance(t, CAM, small, T),
                   contour_distance(t, CAM, turned(T, FLIP_X), T))
    assert d["mug"][0] == 0.0 and d["drill"][0] == 0.0
    assert d["mug"][2] < 0.05 and d["mug"][2] < 2.0 * d["mug"][1], d
    assert d["drill"][2] > 0.1 and d["drill"][2] > 4.0 * d["drill"][1], d


def test_the_mug_has_one_twin_and_the_drill_and_the_bracket_none(templates_cache):
    twins = {n: silhouette_twins(templates_cache(n)[1], CAM) for n in ("mug", "drill", "lbracket")}
    assert len(twins["mug"]) == 1 and np.allclose(twins["mug"][0], FLIP_X, atol=1e-9), twins["mug"]
    assert twins["drill"] == [] and twins["lbracket"] == []
    assert silhouette_twins(templates_cache("mug")[1], CAM) is twins["mug"]  # cached


def test_the_bottle_has_the_twins_of_its_body_frame(templates_cache, shared_meshes):
    """Twins are turns about the body origin. The flat bottle as its mesh has it (origin at its
    base): the same every 180 deg about its long axis only; centred on its box middle (as
    test_tracker centres it): also upside down, about x and about y."""
    half = {a: np.diag(d) for a, d in (("x", [1.0, -1.0, -1.0]), ("y", [-1.0, 1.0, -1.0]), ("z", [-1.0, -1.0, 1.0]))}
    centred = np.eye(4)
    centred[2, 3] = -0.097
    for T_body_mesh, want in ((None, "z"), (centred, "xyz")):
        twins = silhouette_twins(templates_cache("schauma", shared_meshes / "schauma.obj", T_body_mesh)[1], CAM)
        assert len(twins) == len(want), (want, twins)
        for a in want:
            assert any(np.allclose(S, half[a], atol=1e-9) for S in twins), (a, twins)


@requires_render
def test_the_search_takes_the_twin_nearest_the_track(templates_cache):
    """Handed the mug upside down as the search's only candidate, the choice (nearest_twin_of)
    comes back right side up when the track was right side up (the frame scores the two within
    TWIN_TOLERANCE), and stays upside down when the track was; with search.twins=False, and for
    the drill, which has no twin, the candidate is taken as it is."""
    from rbot.recovery import TWIN_TOLERANCE, nearest_twin_of

    body, t = templates_cache("mug")
    T = _pose([-0.3, -0.3, 1.2], [0.0, 0.01, 0.55])  # where the frame scores the two alike (0.918 both)
    frame = render_over_photo([body], [T])
    upside_down = turned(T, FLIP_X)
    near_truth = turned(T, exp_so3(np.radians(8.0) * np.array([0.0, 0.0, 1.0])))
    out = {}
    for twins in (True, False):
        tr = Tracker(t, CAM, TrackerConfig(search=dict(twins=twins)))
        tr.reset(frame, T)
        conf = tr.evaluate(frame, upside_down, upside_down, 0)[0].confidence
        won = [Candidate(upside_down, conf, 200)]
        out[twins] = [nearest_twin_of(tr, frame, T, won, ref, 0) for ref in (near_truth, turned(near_truth, FLIP_X))]
    (r, p), (_, p_flipped_track) = out[True]
    assert rotation_error_deg(p[:3, :3], T[:3, :3]) < ZERO_DEG and abs(r.confidence - conf) <= TWIN_TOLERANCE
    assert np.allclose(p_flipped_track, upside_down)
    assert all(np.allclose(p, upside_down) for _, p in out[False])
    body_d, t_d = templates_cache("drill")
    frame_d = render_over_photo([body_d], [T])
    tr_d = Tracker(t_d, CAM, TrackerConfig())
    tr_d.reset(frame_d, T)
    r, p = nearest_twin_of(tr_d, frame_d, T, [Candidate(upside_down, 0.9, 200)], T, 0)
    assert np.allclose(p, upside_down)


def test_turned_keeps_the_translation():
    T = _pose([0.1, 0.2, 0.3], [0.1, -0.2, 0.7])
    out = turned(T, FLIP_X)
    assert np.array_equal(out[:3, 3], T[:3, 3]) and np.allclose(out[:3, :3], T[:3, :3] @ FLIP_X)
    assert not np.shares_memory(out, T)


class _ScoredTracker:
    """A mug tracker whose evaluate() scores a pose by the nearest of some given poses (the
    confidences seen on a frame of the no-reset runs), to test the choice alone."""

    def __init__(self, templates, scores, twins=True):
        from types import SimpleNamespace

        self.templates, self.intrinsics = templates, CAM
        self.config = SimpleNamespace(search=SimpleNamespace(twins=twins))
        self.scores = scores
        self.evaluated = []

    def evaluate(self, frame, T_given, T, n):
        from types import SimpleNamespace

        conf = min(self.scores, key=lambda kv: rotation_error_deg(kv[0][:3, :3], T[:3, :3]))[1]
        self.evaluated.append(T)
        return SimpleNamespace(confidence=conf, lost=False), T


def test_the_choice_counts_twins_of_any_candidate_and_nothing_else(templates_cache):
    """The mug of /tmp/five a_regular, frame 30 (a frame a twin search met): the two
    candidates are the truth (0.795) and the mug upside down (0.803); their twins score 0.817 (upside
    down) and 0.806 (the truth). The best is upside down; the truth, its twin within 0.02, is nearer
    the track and taken. A candidate 22 deg off the best, nearer the track and as high, is not a
    twin: not taken."""
    from rbot.recovery import nearest_twin_of

    _, t = templates_cache("mug")
    T = _pose([1.1, 0.4, -0.2], [0.0, 0.0, 0.6])
    near = turned(T, exp_so3(np.radians(1.0) * np.array([0.0, 1.0, 0.0])))
    up, near_up = turned(T, FLIP_X), turned(near, FLIP_X)
    track = turned(T, exp_so3(np.radians(2.0) * np.array([1.0, 0.0, 0.0])))
    tr = _ScoredTracker(t, [(T, 0.806), (near_up, 0.817)])
    _, p = nearest_twin_of(tr, None, T, [Candidate(up, 0.803, 200), Candidate(near, 0.795, 200)], track, 0)
    assert rotation_error_deg(p[:3, :3], T[:3, :3]) < 2.0
    off = turned(T, exp_so3(np.radians(22.0) * np.array([0.0, 0.0, 1.0])))
    tr = _ScoredTracker(t, [(T, 1.0), (off, 0.994), (up, 0.97), (turned(off, FLIP_X), 0.97)])
    track = turned(T, exp_so3(np.radians(15.0) * np.array([0.0, 0.0, 1.0])))
    _, p = nearest_twin_of(tr, None, T, [Candidate(T, 1.0, 200), Candidate(off, 0.994, 200)], track, 0)
    assert rotation_error_deg(p[:3, :3], T[:3, :3]) < ZERO_DEG  # conftest: arccos at rounding
    tr = _ScoredTracker(t, [(T, 0.806), (near_up, 0.817)], twins=False)
    _, p = nearest_twin_of(tr, None, T, [Candidate(up, 0.803, 200), Candidate(near, 0.795, 200)], track, 0)
    assert np.allclose(p, up) and len(tr.evaluated) == 1


def test_alike_is_the_pose_or_a_twin_to_ten_degrees_and_a_tenth_of_the_diameter():
    from rbot.twins import alike

    T = _pose([0.4, -0.2, 1.0], [0.0, 0.0, 0.6])
    up = turned(T, FLIP_X)
    assert alike(T, up, [FLIP_X], 0.2) and not alike(T, up, [], 0.2)
    assert alike(T, turned(up, exp_so3(np.radians(9.0) * np.array([0.0, 1.0, 0.0]))), [FLIP_X], 0.2)
    assert not alike(T, turned(up, exp_so3(np.radians(12.0) * np.array([0.0, 1.0, 0.0]))), [FLIP_X], 0.2)
    moved = T.copy()
    moved[0, 3] += 0.021
    assert not alike(T, moved, [FLIP_X], 0.2) and alike(T, moved, [FLIP_X], 0.22)
