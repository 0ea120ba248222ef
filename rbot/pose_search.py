"""Searching for a body's pose inside an image box, without a prior pose: the shared core of
re-detection (rbot.recovery.GlobalSearch) and of starting from a 2D box.

    rotations: a grid of the coarse view sphere x in-plane angles (R_camera_body)
    hypotheses_in_box: for every rotation, the translation that puts the projected contour of the
        body's template view (seen along the line of sight through the box centre) inside the box:
        centred on it, at the depth at which its extent matches the box's
    PoseSearch.search: every hypothesis scored cheaply (contour contrast of a subset of lines at a
        coarse scale, one compiled call), the best few refined with the coarse correspondence
        iterations, the best of those finished with the fine ones; candidates returned with their
        confidence, best first.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .errors import InputError
from .geometry import exp_so3
from .viewsphere import look_at_rotation, view_directions


@lru_cache(maxsize=8)
def rotations(n_divides: int = 1, n_inplane: int = 8) -> np.ndarray:
    """(K, 3, 3) R_camera_body: a camera on each of the 10*4^n + 2 view-sphere directions looking at
    the body, turned about its line of sight by n_inplane angles. Made once per grid (read-only:
    40 ms for the 1,944 rotations of a box start)."""
    out = []
    for p in view_directions(n_divides):
        R_cb = look_at_rotation(p).T
        for a in np.arange(n_inplane) * (2.0 * np.pi / n_inplane):
            out.append(exp_so3(np.array([0.0, 0.0, a])) @ R_cb)
    out = np.array(out)
    out.flags.writeable = False
    return out


def check_box(box, intrinsics) -> tuple:
    """(x, y, w, h) in pixels, finite, w and h >= 4, overlapping the image."""
    try:
        x, y, w, h = (float(v) for v in box)
    except (TypeError, ValueError):
        raise InputError(f"box must be (x, y, w, h) in pixels, got {box!r}") from None
    if not all(np.isfinite([x, y, w, h])):
        raise InputError(f"box must be finite, got {box!r}")
    if w < 4 or h < 4:
        raise InputError(f"box is {w:g} x {h:g} px; it must be at least 4 x 4 px (x, y, w, h: corner, then size)")
    if x + w <= 0 or y + h <= 0 or x >= intrinsics.width or y >= intrinsics.height:
        raise InputError(f"box {box!r} lies outside the {intrinsics.width}x{intrinsics.height} image")
    return x, y, w, h


def hypotheses_in_box(templates, R: np.ndarray, box, intrinsics, depth_scales=(1.0,), n_iterations: int = 3,
                      depth_hint: float | None = None, n_points: int = 128, depth: float | None = None) -> np.ndarray:
    """(K * len(depth_scales), 4, 4) poses, one per rotation R (K, 3, 3) and depth scale: the body on
    the line of sight through the box centre, at the depth at which the projected contour of the
    template view seen from there fills the box (its bounding box's size matched in perspective by a
    few fixed-point steps, its middle moved onto the box centre), times each depth scale.
    A box side on the image border is taken as cut by it: the size comes from the other axis and
    the position from the opposite side; a box cut on both axes needs depth_hint (metres). The
    extent is that of the view's first n_points contour points (a random subset; 128 of 200 cost
    two thirds and find the same poses in rbot's re-detection scenes, 64 missed a cut body).
    depth (m): a known distance; each pose is moved along its line of sight to it after the
    position is matched, once (depth_scales would only repeat the same poses)."""
    if depth is not None:
        depth_hint = depth if depth_hint is None else depth_hint
        depth_scales = (1.0,)
    x, y, w, h = box
    cam = intrinsics
    cut = (x <= 0.5, y <= 0.5, x + w >= cam.width - 0.5, y + h >= cam.height - 0.5)  # left, top, right, bottom
    use_w, use_h = not (cut[0] or cut[2]), not (cut[1] or cut[3])
    if not (use_w or use_h) and depth_hint is None:
        raise InputError(f"box {box!r} is cut by the image border on both axes; its size says nothing about the "
                         "depth: give an approximate distance (Tracker.initialize(..., distance=), "
                         "rbot track --init-distance)")
    u0, v0 = x + 0.5 * w, y + 0.5 * h
    ray = np.array([(u0 - cam.cx) / cam.fx, (v0 - cam.cy) / cam.fy, 1.0])
    o = np.einsum("kji,j->ki", R, ray / np.linalg.norm(ray))  # R^T ray: the line of sight in body axes
    views = np.argmax(o @ templates.orientations.T, axis=1)
    X = np.matmul(templates.centers64[views, :n_points], np.transpose(R, (0, 2, 1)))  # (K, M, 3) contour, rotated
    ext = X.max(axis=1) - X.min(axis=1)
    if use_w or use_h:  # scaled orthographic first guess
        z = ((cam.fx * ext[:, 0] / w if use_w else 0) + (cam.fy * ext[:, 1] / h if use_h else 0)) / (use_w + use_h)
    else:
        z = np.full(len(R), float(depth_hint))
    t = z[:, None] * ray[None, :]
    for _ in range(n_iterations):                           # perspective: match size and position
        P = X + t[:, None, :]
        zc = np.maximum(P[..., 2], 1e-3)
        u = cam.fx * P[..., 0] / zc + cam.cx
        v = cam.fy * P[..., 1] / zc + cam.cy
        lo_u, hi_u, lo_v, hi_v = u.min(axis=1), u.max(axis=1), v.min(axis=1), v.max(axis=1)
        if use_w or use_h:  # > 1: too near
            s = ((np.maximum(hi_u - lo_u, 1e-6) / w if use_w else 0)
                 + (np.maximum(hi_v - lo_v, 1e-6) / h if use_h else 0)) / (use_w + use_h)
            t = t * s[:, None]
        du = _shift(lo_u, hi_u, x, x + w, cut[0], cut[2])
        dv = _shift(lo_v, hi_v, y, y + h, cut[1], cut[3])
        t[:, 0] += du * t[:, 2] / cam.fx
        t[:, 1] += dv * t[:, 2] / cam.fy
    if depth is not None:
        t *= (depth / np.maximum(t[:, 2], 1e-6))[:, None]
    out = []
    for scale in depth_scales:
        T = np.tile(np.eye(4), (len(R), 1, 1))
        T[:, :3, :3] = R
        T[:, :3, 3] = t * scale
        out.append(T)
    return np.concatenate(out)


def _shift(lo, hi, box_lo, box_hi, cut_lo, cut_hi):
    """Image shift (px) that puts the projected extent [lo, hi] on the box: on its middle, or on its
    side that the image border did not cut."""
    if cut_lo and not cut_hi:
        return box_hi - hi
    if cut_hi and not cut_lo:
        return box_lo - lo
    return 0.5 * (box_lo + box_hi) - 0.5 * (lo + hi)


@dataclass
class Candidate:
    """A pose found by the search: T_camera_body (4x4), its confidence (as TrackResult's) and valid lines."""

    T_camera_body: np.ndarray
    confidence: float
    n_valid_lines: int


class PoseSearch:
    """Pose search inside boxes for one tracker (its templates, camera, config, backend).

    n_divides / n_inplane: the rotation grid (42 x 8 = 336 rotations by default); prescore_lines:
    lines per hypothesis in the cheap scoring; prescore_scale: their segment length (px); refine:
    how many of the best-scored hypotheses get the coarse correspondence iterations."""

    def __init__(self, tracker, n_divides: int = 1, n_inplane: int = 8, prescore_lines: int = 32,
                 prescore_scale: int = 4, refine: int = 4, depth_scales=(1.0,)):
        self.tracker = tracker
        self.R = rotations(n_divides, n_inplane)
        self.method_small = tracker.method.with_lines(prescore_lines)
        self.prescore_scale = prescore_scale
        self.refine = refine
        self.depth_scales = tuple(depth_scales)

    @staticmethod
    def grid(n_divides: int = 1, n_inplane: int = 8) -> np.ndarray:
        """(K, 4, 4) poses with the rotations of that grid and no translation (a copy)."""
        R = rotations(n_divides, n_inplane)
        Ts = np.zeros((len(R), 4, 4))
        Ts[:, :3, :3], Ts[:, 3, 3] = R, 1.0
        return Ts

    def hypotheses(self, box, depth_hint=None, depth=None, first=None) -> np.ndarray:
        """Poses of the rotation grid in `box` (hypotheses_in_box); first (K, 3, 3): rotations tried
        before the grid (a last good or a given rotation), at the depth that fills the box."""
        t, cam = self.tracker.templates, self.tracker.intrinsics
        Ts = hypotheses_in_box(t, self.R, box, cam, self.depth_scales, depth_hint=depth_hint, depth=depth)
        if first is None:
            return Ts
        return np.concatenate([hypotheses_in_box(t, first, box, cam, depth_hint=depth_hint, depth=depth), Ts])

    def prescore(self, frame, Ts) -> np.ndarray:
        """(K,) cheap scores of the poses Ts (contrast of a few coarse lines; 0 with too few lines)."""
        tr = self.tracker
        contrast, count = tr.backend.score_many(self.method_small, tr.histograms, frame, Ts, self.prescore_scale)
        return np.where(count >= self.method_small.config.lines.min_valid_lines, contrast, 0.0)

    def search(self, frame, box, hypotheses=None, n_candidates: int = 3, n_first: int = 0) -> list:
        """Candidates in `box` (x, y, w, h px), best first: the best-prescored hypotheses, and the
        first n_first of them whatever their prescore (the rotations a caller asked to try first),
        refined with the coarse iterations, the best few finished with the fine iterations and
        scored as the tracker scores a final pose. Uses the tracker's current colour model."""
        tr = self.tracker
        cfg = tr.config
        Ts = self.hypotheses(box) if hypotheses is None else hypotheses
        scores = self.prescore(frame, Ts)
        order = np.argsort(-scores, kind="stable")[: self.refine]
        order = np.concatenate([np.arange(min(n_first, len(Ts))), order[order >= n_first]])
        coarse = range(min(3, cfg.optimizer.n_corr_iterations))
        refined = []
        for k in order:
            if scores[k] <= 0:
                continue
            T, _ = tr.iterate(frame, Ts[k], coarse)
            r, _ = tr.evaluate(frame, Ts[k], T, 0)
            refined.append((r.confidence, T))
        refined.sort(key=lambda c: -c[0])
        out = []
        for _, T in refined[:n_candidates]:
            T, n = tr.iterate(frame, T, range(len(coarse), cfg.optimizer.n_corr_iterations))
            r, p = tr.evaluate(frame, T, T, n)
            if p is not None:
                out.append(Candidate(p, r.confidence, r.n_valid_lines))
        out.sort(key=lambda c: -c.confidence)
        return out
