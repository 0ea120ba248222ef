"""Finding a lost body again: hypotheses around the last good pose, refined coarsely, the most
confident finished and accepted only if it is no longer lost.

A recovery strategy is any object with `search(tracker, frame, T_given, result, T_final)
-> (result, T_final)`; the tracker calls it when a frame is lost and a last good pose exists.
A global re-detection (candidates anywhere in the image) belongs here, beside LocalSearch.
"""
from __future__ import annotations

import numpy as np

from .geometry import exp_so3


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
        cfg = tracker.config
        coarse = range(min(3, cfg.n_corr_iterations))
        best_T, best_conf = None, result.confidence
        for T_h in local_hypotheses(tracker.last_good_pose, cfg, tracker.intrinsics):
            T, _ = tracker.iterate(frame, T_h, coarse, fused=False)
            r, _ = tracker.evaluate(frame, T_given, T, 0)
            if r.confidence > best_conf and r.n_valid_lines >= cfg.min_valid_lines:
                best_T, best_conf = T, r.confidence
        if best_T is None:
            return result, T_final
        T, n = tracker.iterate(frame, best_T, range(len(coarse), cfg.n_corr_iterations))
        r, p = tracker.evaluate(frame, T_given, T, result.n_iterations + n)
        if p is None or r.lost or r.confidence <= result.confidence:
            return result, T_final
        r.recovered = True
        return r, p
