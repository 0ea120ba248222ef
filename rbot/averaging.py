"""A frame's correspondence iterations and the pose they end at (TrackerConfig.average_last).

At the finest scale each correspondence iteration still turns the pose by 1-2 deg about the
directions the contour barely constrains, back and forth; the mean of the poses after the last
`average_last` iterations (rbot.backends.base.mean_pose) lies nearer the truth. A track gone wrong
is averaged too and comes back more slowly, so the mean is kept only where the frame scores it at
least `average_min_confidence`; below, the pose after the last iteration is scored and kept
(docs/results.md, "Ninth session").
"""
from __future__ import annotations


def iterate_and_evaluate(tracker, frame, T_given, start, method):
    """All correspondence iterations of `method` from pose `start`, then the confidence:
    (TrackResult, final pose or None) as Tracker.evaluate gives them."""
    cfg = tracker.config
    iterations = range(method.config.n_corr_iterations)
    if cfg.average_last <= 1:
        T, n = tracker.iterate(frame, start, iterations, method=method)
        return tracker.evaluate(frame, T_given, T, n)
    T_mean, n, T_last = tracker.iterate(frame, start, iterations, method=method, average=cfg.average_last)
    result, T_final = tracker.evaluate(frame, T_given, T_mean, n)
    if result.confidence >= cfg.average_min_confidence:
        return result, T_final
    return tracker.evaluate(frame, T_given, T_last, n)
