"""Finding a lost body again.

A recovery strategy is any object with `search(tracker, frame, T_given, result, T_final)
-> (result, T_final)`; the tracker calls it when a frame is lost and a last good pose exists, and,
with TrackerConfig.doubt_threshold, on a frame that is not lost but less confident than that
(result.lost is then False: a second opinion).
LocalSearch tries hypotheses around the last good pose; GlobalSearch looks anywhere in the image
(regions the colour model calls foreground, orientations of a coarse view sphere); Recovery runs
the local search on the first lost frame and the global one on the frames after it.
"""
from __future__ import annotations

import numpy as np

from .averaging import iterate_and_evaluate
from .geometry import exp_so3

DOUBT_MARGIN = 0.05  # how much more confident a second opinion must be than the doubtful pose
SEARCH_REFINE = 16  # search_here: how many of the best-prescored rotations get the coarse iterations
SEARCH_MARGIN = DOUBT_MARGIN  # search_here: how much more confident a candidate must be than the frame's pose
SEARCH_FINISH = 2  # search_here: how many of the coarsely refined candidates get the fine iterations
TWIN_TOLERANCE = 0.02  # search_here: twins of the best scoring this close to it count as as good


def local_hypotheses(T_good, config, intrinsics) -> list:
    """Starting poses around the last good pose: +-30 deg about the line of sight and about the two
    image axes (through the body centre), lateral shifts of 1.5x the reach of the coarsest
    correspondence lines, and +-12 % depth; at most config.recovery_max_hypotheses of them."""
    t = T_good[:3, 3]
    z = t / np.linalg.norm(t)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    reach_px = 0.5 * config.n_segments * max(config.scales)
    a = 1.5 * reach_px * float(np.linalg.norm(t)) / intrinsics.fx
    out = []
    for axis, ang in ((z, 30), (z, -30), (x, 30), (x, -30), (y, 30), (y, -30)):
        T = T_good.copy()
        T[:3, :3] = exp_so3(axis * np.radians(ang)) @ T_good[:3, :3]
        out.append(T)
    for shift in (a * x, -a * x, a * y, -a * y, 0.12 * t, -0.12 * t):
        T = T_good.copy()
        T[:3, 3] = t + shift
        out.append(T)
    order = [0, 6, 2, 8, 1, 7, 3, 9, 4, 10, 5, 11]  # interleave rotations and shifts
    return [out[k] for k in order][: config.recovery_max_hypotheses]


class LocalSearch:
    """Refine each local hypothesis with the three coarse correspondence iterations, keep the most
    confident, finish it with the fine ones; accept it only if it is no longer lost (measured:
    accepting near-threshold poses and refreshing the colour model there lowered the no-reset
    success from 56 % to 50 %)."""

    def search(self, tracker, frame, T_given, result, T_final):
        return _around(tracker, frame, T_given, result, T_final, tracker.last_good_pose, result.confidence)

    def second_opinion(self, tracker, frame, T_given, result, T_final):
        """A doubtful frame (not lost, confidence below config.doubt_threshold): the same
        hypotheses around the frame's own pose; one replaces it only if it scores DOUBT_MARGIN higher."""
        return _around(tracker, frame, T_given, result, T_final, T_final, result.confidence + DOUBT_MARGIN)


def _around(tracker, frame, T_given, result, T_final, T_centre, need: float):
    """(result, pose): the best of local_hypotheses(T_centre) refined (refine_best) if it is more
    confident than `need`, flagged recovered; else the frame's own (result, T_final)."""
    found = refine_best(tracker, frame, T_given, result,
                        local_hypotheses(T_centre, tracker.config, tracker.intrinsics), floor=need, need=need)
    if found is None:
        return result, T_final
    r, p = found
    r.recovered = True
    return r, p


def doubtful(tracker, confidence: float) -> bool:
    """Whether a predicted frame ending at `confidence` is tracked again from the given pose:
    below config.restart_threshold, or more than config.restart_drop below the previous frame's
    confidence (the last one the tracker's history holds)."""
    cfg = tracker.config
    if confidence < cfg.restart_threshold:
        return True
    frames = tracker.history.frames
    return cfg.restart_drop > 0 and bool(frames) and confidence < frames[-1][2] - cfg.restart_drop


def look_again(tracker, frame, T_given, T_start, result, T_final):
    """(result, pose) of a predicted frame looked at again: tracked from the given pose too when
    doubtful (restart), then, on the frames config.search_every picks, other rotations at its
    position (search_here)."""
    if doubtful(tracker, result.confidence):
        result, T_final = restart(tracker, frame, T_given, T_start, result, T_final)
    return search_here(tracker, frame, T_given, result, T_final)


def search_here(tracker, frame, T_given, result, T_final):
    """(result, pose): on every config.search_every-th frame (by the history's frame index) that
    ends less confident than config.search_below (lost ones only without config.recovery, which
    searches those itself), the rotations of the box start's coarse grid
    (42 view directions x 8 in-plane angles) at the tracked position, prescored cheaply, the best
    refined (rbot.pose_search.PoseSearch); the best candidate (with config.search_twins, the one of
    it and its silhouette twins nearest the track: nearest_twin_of) replaces the pose if it scores
    SEARCH_MARGIN higher, flagged recovered, and the velocity is dropped (a jump is not motion)."""
    from .pose_search import PoseSearch

    cfg = tracker.config
    if (not cfg.search_every or T_final is None or result.confidence >= cfg.search_below
            or (result.lost and cfg.recovery) or (tracker.history.index + 1) % cfg.search_every):
        return result, T_final
    t0 = tracker.timers.tic()
    Ts = PoseSearch.grid()
    Ts[:, :3, 3] = T_final[:3, 3]
    found = PoseSearch(tracker, refine=SEARCH_REFINE).search(frame, None, Ts, n_candidates=SEARCH_FINISH)
    r, p = nearest_twin_of(tracker, frame, T_given, found, T_final, result.n_iterations) if found else (None, None)
    tracker.timers.toc("search", t0)
    if p is None or r.lost or r.confidence < result.confidence + SEARCH_MARGIN:
        return result, T_final
    r.recovered = True
    tracker.motion.reset()
    return r, p


def nearest_twin_of(tracker, frame, T_given, found, T_ref, n_iterations: int):
    """(result, pose) from the search's candidates `found` and their silhouette twins (rbot.twins,
    scored on the frame): of the best-scoring pose and the poses that are it or a twin of it
    (rbot.twins.alike: to 10 deg and a tenth of the diameter) scoring within TWIN_TOLERANCE of it,
    the one nearest T_ref's rotation. When the image cannot tell a pose from its twin (a mug upside
    down), the one that keeps the track where it was. Without config.search_twins: the best candidate."""
    from .twins import alike, silhouette_twins, turned

    if not tracker.config.search_twins:
        return tracker.evaluate(frame, T_given, found[0].T_camera_body, n_iterations)
    twins = silhouette_twins(tracker.templates, tracker.intrinsics)
    pool = []
    for c in found:
        pool.append((c.confidence, c.T_camera_body))
        for S in twins:
            r, p = tracker.evaluate(frame, T_given, turned(c.T_camera_body, S), 0)
            if p is not None and not r.lost:
                pool.append((r.confidence, p))
    top, T_top = max(pool, key=lambda o: o[0])
    d = tracker.templates.diameter
    R_ref = T_ref[:3, :3]
    _, T = max(((conf, T) for conf, T in pool if conf >= top - TWIN_TOLERANCE and alike(T_top, T, twins, d)),
               key=lambda o: float(np.trace(R_ref.T @ o[1][:3, :3])))
    return tracker.evaluate(frame, T_given, T, n_iterations)


def restart(tracker, frame, T_given, T_start, result, T_final):
    """(result, pose): the frame tracked again from T_given itself (the previous frame's pose, no
    prediction) with the normal method; taken if it is more confident than the one from the
    predicted start T_start. Not tried when the prediction moved the body's image by less than
    config.restart_min_px (default 0: always), nor when the start was T_given itself (no velocity yet:
    the same iterations would give the same pose)."""
    cfg = tracker.config
    if np.array_equal(T_start, T_given) or (
            cfg.restart_min_px > 0 and tracker.method.image_motion_px(T_given, T_start) < cfg.restart_min_px):
        return result, T_final
    r, p = iterate_and_evaluate(tracker, frame, T_given, T_given, tracker.method)
    r.n_iterations += result.n_iterations
    if p is None or r.confidence <= result.confidence:
        result.n_iterations = r.n_iterations
        return result, T_final
    return r, p


def refine_best(tracker, frame, T_given, result, hypotheses, floor: float, need=None):
    """Refine each hypothesis with the coarse correspondence iterations, keep the most confident
    above `floor`, finish it with the fine iterations: (result, pose) if that is no longer lost
    and more confident than `need` (default: `result`'s confidence), else None."""
    cfg = tracker.config
    coarse = range(min(3, cfg.n_corr_iterations))
    best_T, best_conf = None, floor
    for T_h in hypotheses:
        T, _ = tracker.iterate(frame, T_h, coarse)
        r, _ = tracker.evaluate(frame, T_given, T, 0)
        if r.confidence > best_conf and r.n_valid_lines >= cfg.min_valid_lines:
            best_T, best_conf = T, r.confidence
    if best_T is None:
        return None
    T, n = tracker.iterate(frame, best_T, range(len(coarse), cfg.n_corr_iterations))
    r, p = tracker.evaluate(frame, T_given, T, result.n_iterations + n)
    if p is None or r.lost or r.confidence <= (result.confidence if need is None else need):
        return None
    return r, p


def colour_regions(histograms, frame, max_regions: int = 3, step: int = 4, threshold: float = 0.6,
                   min_area_px: float = 64.0) -> list:
    """Image regions whose colours the colour model calls foreground: [(u, v, size_px, box), ...],
    the largest first. The posterior p_f is looked up on every `step`-th pixel, thresholded, opened
    (3x3) and split into connected components; u, v (px) is a component's centroid, size_px the
    square root of its area and box its bounding box (x, y, w, h), all in full-image pixels."""
    import cv2

    small = np.ascontiguousarray(frame[step // 2::step, step // 2::step])
    pf = histograms.posterior(small)
    mask = cv2.morphologyEx((pf > threshold).astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    comps = [k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] * step * step >= min_area_px]
    comps.sort(key=lambda k: -stats[k, cv2.CC_STAT_AREA])
    out = []
    for k in comps[:max_regions]:
        x, y, w, h = (float(stats[k, c]) * step for c in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH,
                                                             cv2.CC_STAT_HEIGHT))
        out.append((float(centroids[k][0] * step + step // 2), float(centroids[k][1] * step + step // 2),
                    float(np.sqrt(stats[k, cv2.CC_STAT_AREA]) * step), (x, y, w, h)))
    return out


def colour_candidates(histograms, frame, max_candidates: int = 3, step: int = 4, threshold: float = 0.6,
                      min_area_px: float = 64.0) -> list:
    """colour_regions without the boxes: [(u, v, size_px), ...], the largest first."""
    return [r[:3] for r in colour_regions(histograms, frame, max_candidates, step, threshold, min_area_px)]


def grown(box, factor: float) -> tuple:
    """The box (x, y, w, h px) scaled by `factor` about its centre."""
    x, y, w, h = box
    return (x - 0.5 * (factor - 1) * w, y - 0.5 * (factor - 1) * h, factor * w, factor * h)


class GlobalSearch:
    """Re-detection anywhere in the image. On each lost frame, one of the regions the colour model
    calls foreground (colour_regions, the largest first, in turn over the following lost frames),
    its bounding box grown by 20 %, and a pose search in it (rbot.pose_search.PoseSearch: a grid of
    336 rotations and the last good one, depth from the box, cheap scoring, the best refined). A
    candidate at least config.global_min_confidence confident is returned still flagged lost: the
    track counts as found only when the next frame, tracked from it, is not lost (confirmation over
    two frames)."""

    def __init__(self):
        self._search = None
        self._turn = 0

    def search(self, tracker, frame, T_given, result, T_final):
        from .pose_search import PoseSearch
        from .tracker import TrackResult

        if self._search is None or self._search.tracker is not tracker:
            self._search = PoseSearch(tracker)
        regions = colour_regions(tracker.histograms, frame)
        if not regions:
            return result, T_final
        box = grown(regions[self._turn % len(regions)][3], 1.2)
        self._turn += 1
        T_good = tracker.last_good_pose
        hint = None if T_good is None else T_good[2, 3]
        # the last good rotation first: a body that comes back as it left
        Ts = self._search.hypotheses(box, hint, first=None if T_good is None else T_good[:3, :3][None])
        n_first = 0
        if T_good is not None:  # a body does not come back at 3x or a third of the distance it left at
            z = Ts[:, 2, 3]
            keep = (z > 0.5 * T_good[2, 3]) & (z < 2.0 * T_good[2, 3])
            n_first = int(keep[0])
            Ts = Ts[keep]
            if not len(Ts):
                return result, T_final
        # the last good rotation is refined whatever its cheap score (it ranked 25th of 335 in a
        # body cut by the image border, where the box misplaces it by 4.5 cm)
        cands = self._search.search(frame, box, Ts, n_candidates=2, n_first=n_first)
        if not cands or cands[0].confidence < tracker.config.global_min_confidence:
            return result, T_final
        c = cands[0]
        return TrackResult(c.T_camera_body, c.n_valid_lines, c.confidence, True, result.n_iterations,
                           recovered=True), None


class Recovery:
    """The local search on the first lost frame after a good one; with config.global_search, the
    global search on the lost frames after it (and when the local search fails)."""

    def __init__(self):
        self.local = LocalSearch()
        self.global_ = GlobalSearch()
        self._lost_run = 0

    def reset(self) -> None:
        """Forget the run of lost frames and the global search's place among the regions (Tracker.reset)."""
        self._lost_run = 0
        self.global_ = GlobalSearch()

    def note(self, lost: bool) -> None:
        self._lost_run = self._lost_run + 1 if lost else 0

    def search(self, tracker, frame, T_given, result, T_final):
        if not result.lost:  # a doubtful frame
            return self.local.second_opinion(tracker, frame, T_given, result, T_final)
        first = self._lost_run == 0
        if first or not tracker.config.global_search:
            r, p = self.local.search(tracker, frame, T_given, result, T_final)
            if not r.lost or not tracker.config.global_search:
                return r, p
        return self.global_.search(tracker, frame, T_given, result, T_final)
