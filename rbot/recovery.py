"""Finding a lost body again.

A recovery strategy is any object with `search(tracker, frame, T_given, result, T_final)
-> (result, T_final)`; the tracker calls it when a frame is lost and a last good pose exists.
LocalSearch tries hypotheses around the last good pose; GlobalSearch looks anywhere in the image
(regions the colour model calls foreground, orientations of a coarse view sphere); Recovery runs
the local search on the first lost frame and the global one on the frames after it.
"""
from __future__ import annotations

import numpy as np

from .geometry import exp_so3
from .viewsphere import look_at_rotation, view_directions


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
        found = refine_best(tracker, frame, T_given, result,
                            local_hypotheses(tracker.last_good_pose, tracker.config, tracker.intrinsics),
                            floor=result.confidence)
        if found is None:
            return result, T_final
        r, p = found
        r.recovered = True
        return r, p


def refine_best(tracker, frame, T_given, result, hypotheses, floor: float):
    """Refine each hypothesis with the coarse correspondence iterations, keep the most confident
    above `floor`, finish it with the fine iterations: (result, pose) if that is no longer lost
    and more confident than `result`, else None."""
    cfg = tracker.config
    coarse = range(min(3, cfg.n_corr_iterations))
    best_T, best_conf = None, floor
    for T_h in hypotheses:
        T, _ = tracker.iterate(frame, T_h, coarse, fused=False)
        r, _ = tracker.evaluate(frame, T_given, T, 0)
        if r.confidence > best_conf and r.n_valid_lines >= cfg.min_valid_lines:
            best_T, best_conf = T, r.confidence
    if best_T is None:
        return None
    T, n = tracker.iterate(frame, best_T, range(len(coarse), cfg.n_corr_iterations))
    r, p = tracker.evaluate(frame, T_given, T, result.n_iterations + n)
    if p is None or r.lost or r.confidence <= result.confidence:
        return None
    return r, p


def colour_candidates(histograms, frame, max_candidates: int = 3, step: int = 4, threshold: float = 0.6,
                      min_area_px: float = 64.0) -> list:
    """Image regions whose colours the colour model calls foreground: [(u, v, size_px), ...], the
    largest first. The posterior p_f is looked up on every `step`-th pixel, thresholded, opened
    (3x3) and split into connected components; u, v (px) is a component's centroid and size_px the
    square root of its area (px), both in full-image pixels."""
    import cv2

    small = np.ascontiguousarray(frame[step // 2::step, step // 2::step])
    pf = histograms.posterior_f[histograms.bin_index(small)]
    mask = cv2.morphologyEx((pf > threshold).astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    comps = [(stats[k, cv2.CC_STAT_AREA], centroids[k]) for k in range(1, n)]
    comps = [c for c in comps if c[0] * step * step >= min_area_px]
    comps.sort(key=lambda c: -c[0])
    return [(float(c[1][0] * step + step // 2), float(c[1][1] * step + step // 2), float(np.sqrt(c[0]) * step))
            for c in comps[:max_candidates]]


class GlobalSearch:
    """Re-detection anywhere in the image. On each lost frame: candidate regions from the colour
    model (colour_candidates); at each, the depth of the last good pose (a region's size in the
    colour mask measured the body's size too poorly to give depth), and rotations: the last good one first, then the 12 directions of
    an icosahedron x 4 in-plane rotations, taken in turn over the following lost frames; each
    hypothesis gets the coarse correspondence iterations, the most confident is finished with the
    fine ones. A pose that is no longer lost is returned still flagged lost: the track counts as
    found only when the next frame, tracked from it, is not lost (confirmation over two frames)."""

    def __init__(self):
        self._grid = None
        self._cursor = 0

    def _rotations(self):
        if self._grid is None:
            rots = []
            for p in view_directions(0):
                R_cb = look_at_rotation(p).T
                for a in (0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi):
                    rots.append(exp_so3(np.array([0.0, 0.0, a])) @ R_cb)
            self._grid = rots
        return self._grid

    def hypotheses(self, tracker, frame, budget: int) -> list:
        T_good = tracker.last_good_pose
        cam = tracker.intrinsics
        cands = colour_candidates(tracker.histograms, frame)
        if not cands or T_good is None:
            return []
        z = T_good[2, 3]  # the depth of the last good pose: the coarse iterations correct it
        grid = self._rotations()
        out = []
        per_candidate = max(1, budget // len(cands))
        for k, (cu, cv, size) in enumerate(cands):
            ray = np.array([(cu - cam.cx) / cam.fx, (cv - cam.cy) / cam.fy, 1.0])
            rots = [T_good[:3, :3]] + [grid[(self._cursor + j) % len(grid)] for j in range(per_candidate - 1)]
            for j, R in enumerate(rots):
                T = np.eye(4)
                T[:3, :3] = R
                T[:3, 3] = z * (1.0, 0.85, 1.2)[j % 3] * ray  # depths around the last good one, in turn
                out.append(T)
        self._cursor = (self._cursor + per_candidate - 1) % len(grid)
        return out[:budget]

    def search(self, tracker, frame, T_given, result, T_final):
        found = refine_best(tracker, frame, T_given, result,
                            self.hypotheses(tracker, frame, tracker.config.global_hypotheses_per_frame), floor=-1.0)
        if found is None:
            return result, T_final
        r, _ = found
        r.lost = True  # a candidate: found only if the next frame confirms it
        r.recovered = True
        return r, None


class Recovery:
    """The local search on the first lost frame after a good one; with config.global_search, the
    global search on the lost frames after it (and when the local search fails)."""

    def __init__(self):
        self.local = LocalSearch()
        self.global_ = GlobalSearch()
        self._lost_run = 0

    def reset(self) -> None:
        """Forget the run of lost frames and the global search's place in its grid (Tracker.reset)."""
        self._lost_run = 0
        self.global_ = GlobalSearch()

    def note(self, lost: bool) -> None:
        self._lost_run = self._lost_run + 1 if lost else 0

    def search(self, tracker, frame, T_given, result, T_final):
        first = self._lost_run == 0
        if first or not tracker.config.global_search:
            r, p = self.local.search(tracker, frame, T_given, result, T_final)
            if not r.lost or not tracker.config.global_search:
                return r, p
        return self.global_.search(tracker, frame, T_given, result, T_final)
