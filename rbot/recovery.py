"""Finding a lost body again, and looking again at a doubtful frame.

A recovery strategy is any object with `search(tracker, frame, T_given, result, T_final)
-> (result, T_final)`; the tracker calls it when a frame is lost and a last good pose exists.
LocalSearch tries hypotheses around the last good pose. look_again (restart, search_here) is
what a predicted frame gets when it ends doubtful: tracked again from the given pose, and on every
search.every-th frame other rotations at its position.
"""
from __future__ import annotations

import numpy as np

from .geometry import exp_so3
from .pose_search import PoseSearch
from .twins import alike, silhouette_twins, turned

SEARCH_REFINE = 16  # search_here: how many of the best-prescored rotations get the coarse iterations
SEARCH_MARGIN = 0.05  # search_here: how much more confident a candidate must be than the frame's pose
SEARCH_FINISH = 2  # search_here: how many of the coarsely refined candidates get the fine iterations
TWIN_TOLERANCE = 0.02  # search_here: twins of the best scoring this close to it count as as good


def local_hypotheses(T_good, config, intrinsics) -> list:
    """Starting poses around the last good pose: +-30 deg about the line of sight and about the two
    image axes (through the body centre), lateral shifts of 1.5x the reach of the coarsest
    correspondence lines, and +-12 % depth; at most config.recovery.max_hypotheses of them."""
    t = T_good[:3, 3]
    z = t / np.linalg.norm(t)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    reach_px = 0.5 * config.lines.n_segments * max(config.lines.scales)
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
    return [out[k] for k in order][: config.recovery.max_hypotheses]


class LocalSearch:
    """Refine each local hypothesis with the three coarse correspondence iterations, keep the most
    confident, finish it with the fine ones; accept it only if it is no longer lost (measured:
    accepting near-threshold poses and refreshing the colour model there lowered the no-reset
    success from 56 % to 50 %)."""

    def search(self, tracker, frame, T_given, result, T_final):
        """(result, pose): the best of local_hypotheses(last good pose) refined (refine_best) if it is
        more confident than the lost frame, flagged recovered; else the frame's own (result, T_final)."""
        found = refine_best(tracker, frame, T_given, result,
                            local_hypotheses(tracker.last_good_pose, tracker.config, tracker.intrinsics),
                            floor=result.confidence)
        if found is None:
            return result, T_final
        r, p = found
        r.recovered = True
        return r, p


def look_again(tracker, frame, T_given, T_start, result, T_final):
    """(result, pose) of a predicted frame looked at again: tracked from the given pose too when
    doubtful (below restart.threshold: restart), then, on the frames config.search.every picks, other rotations at its
    position (search_here)."""
    if result.confidence < tracker.config.restart.threshold:
        result, T_final = restart(tracker, frame, T_given, T_start, result, T_final)
    return search_here(tracker, frame, T_given, result, T_final)


def search_here(tracker, frame, T_given, result, T_final):
    """(result, pose): on every config.search.every-th frame (by the history's frame index) that
    ends less confident than config.search.below (lost ones only without config.recovery.enabled, which
    searches those itself), the rotations of the box start's coarse grid
    (42 view directions x 8 in-plane angles) at the tracked position, prescored cheaply, the best
    refined (rbot.pose_search.PoseSearch); the best candidate (with config.search.twins, the one of
    it and its silhouette twins nearest the track: nearest_twin_of) replaces the pose if it scores
    SEARCH_MARGIN higher, flagged recovered, and the velocity is dropped (a jump is not motion)."""
    cfg = tracker.config
    if (not cfg.search.every or T_final is None or result.confidence >= cfg.search.below
            or (result.lost and cfg.recovery.enabled) or (tracker.history.index + 1) % cfg.search.every):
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
    down), the one that keeps the track where it was. Without config.search.twins: the best candidate."""
    if not tracker.config.search.twins:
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
    predicted start T_start. Not tried when the start was T_given itself (no velocity yet: the same
    iterations would give the same pose)."""
    if np.array_equal(T_start, T_given):
        return result, T_final
    r, p = tracker.iterate_and_evaluate(frame, T_given, T_given, tracker.method)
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
    coarse = range(min(3, cfg.optimizer.n_corr_iterations))
    best_T, best_conf = None, floor
    for T_h in hypotheses:
        T, _ = tracker.iterate(frame, T_h, coarse)
        r, _ = tracker.evaluate(frame, T_given, T, 0)
        if r.confidence > best_conf and r.n_valid_lines >= cfg.lines.min_valid_lines:
            best_T, best_conf = T, r.confidence
    if best_T is None:
        return None
    T, n = tracker.iterate(frame, best_T, range(len(coarse), cfg.optimizer.n_corr_iterations))
    r, p = tracker.evaluate(frame, T_given, T, result.n_iterations + n)
    if p is None or r.lost or r.confidence <= (result.confidence if need is None else need):
        return None
    return r, p
