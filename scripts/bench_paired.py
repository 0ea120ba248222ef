"""The cost of one configuration over another, measured frame by frame in one process: two
trackers on the same frames, their track() calls alternated (A B, then B A on the next frame), so
that the drift of this VM's speed (up to 2x within minutes) falls on both alike. Reports the mean
and median per-frame difference with a bootstrap 95 % interval.

Usage: .venv/bin/python scripts/bench_paired.py ROOT
       [--a plain|defaults-no-restart|defaults-no-search|defaults-no-twins]
       [--b prediction|defaults|two-bodies|two-trackers] [--frames 200] [--passes 3] [--threads N] [--variant c_noisy]
ROOT: rendered RBOT-style sequences (a_regular of every object, or --variant; for --b two-bodies the d_occlusion
frames, A one body and B a MultiTracker of the body and the occluder, as d_occlusion_modeled; for
--b two-trackers B is two independent Trackers of the same two bodies, without occlusion: the
floor that a MultiTracker's occlusion handling adds to; --threads N: the MultiTracker tracks its
bodies on N threads). Each
tracker follows the RBOT protocol on its own (reset to the truth when 5 cm off); the first 20
frames of a pass are not timed.
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from rbot import Tracker
from rbot.bench.dataset import RbotDataset
from rbot.cli import make_tracker_factory
from rbot.config import TRACK_DEFAULTS

CONFIGS = {"plain": {}, "prediction": {"motion.prediction": True}, "defaults": dict(TRACK_DEFAULTS),
           "defaults-no-restart": {**TRACK_DEFAULTS, "restart.threshold": 0.0, "search.every": 0},
           "defaults-no-search": {**TRACK_DEFAULTS, "search.every": 0},
           "defaults-no-twins": {**TRACK_DEFAULTS, "search.twins": False}}


class _Independent:
    """Two Trackers side by side, with a MultiTracker's track / reset: the cost without occlusion."""

    def __init__(self, trackers):
        self.trackers = trackers

    def track(self, frame, poses):
        return [tr.track(frame, T) for tr, T in zip(self.trackers, poses)]

    def reset(self, frame, poses):
        for tr, T in zip(self.trackers, poses):
            tr.reset(frame, T)


def _step(tr, frame, T, truth):
    """One timed track() call (a list of poses for a MultiTracker, the first body judged)."""
    t0 = time.perf_counter()
    r = tr.track(frame, T)
    dt = time.perf_counter() - t0
    T = [x.T_camera_body for x in r] if isinstance(r, list) else r.T_camera_body
    first, want = (T[0], truth[0]) if isinstance(T, list) else (T, truth)
    if np.linalg.norm(first[:3, 3] - want[:3, 3]) > 0.05:
        T = truth
        tr.reset(frame, T)
    return T, dt


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--a", default="plain", choices=sorted(CONFIGS))
    ap.add_argument("--b", default="prediction", choices=sorted(CONFIGS) + ["two-bodies", "two-trackers"])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--passes", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="--b two-bodies: MultiTracker(threads=N)")
    ap.add_argument("--variant", default="a_regular", help="the frames of one configuration against another")
    args = ap.parse_args()
    ds = RbotDataset(args.root)
    gt = ds.poses_first
    fa = make_tracker_factory("srt3d", **CONFIGS[args.a])
    two = args.b in ("two-bodies", "two-trackers")
    fb = make_tracker_factory("srt3d", **CONFIGS[args.a if two else args.b])
    variant = "d_occlusion" if two else args.variant
    ta, tb = [], []
    for p in range(args.passes + 1):  # pass 0 warms caches and the compiled code
        for o in ds.objects:
            frames = [ds.frame(o, variant, i) for i in range(args.frames)]
            A = fa(ds, o, variant)
            if args.b == "two-trackers":
                _, t2 = fb.templates_of(ds, ds.occluder_mesh_path(), "occluder")
                B = _Independent([fb(ds, o, variant), Tracker(t2, ds.camera_of(o, variant), fb.config)])
            else:
                B = fb(ds, o, "d_occlusion_modeled" if two else variant)
                if args.threads > 1:
                    B.threads = args.threads
            gb = [[a, b] for a, b in zip(gt, ds.poses_second)] if two else gt
            A.reset(frames[0], gt[0])
            B.reset(frames[0], gb[0])
            Ta, Tb = gt[0], gb[0]
            for i in range(1, args.frames):
                if i % 2:
                    Ta, da = _step(A, frames[i], Ta, gt[i])
                    Tb, db = _step(B, frames[i], Tb, gb[i])
                else:
                    Tb, db = _step(B, frames[i], Tb, gb[i])
                    Ta, da = _step(A, frames[i], Ta, gt[i])
                if p and i >= 20:
                    ta.append(da * 1000)
                    tb.append(db * 1000)
    ta, tb = np.array(ta), np.array(tb)
    d = tb - ta
    rng = np.random.default_rng(0)
    boot = rng.choice(d, size=(2000, len(d))).mean(axis=1)
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"date {time.strftime('%Y-%m-%d %H:%M')}; {args.passes} passes x {len(ds.objects)} objects x "
          f"{args.frames - 21} timed frames")
    print("| configuration | mean ms | median ms |\n|---|---|---|\n"
          f"| {args.a} | {ta.mean():.3f} | {np.median(ta):.3f} |\n"
          f"| {args.b} | {tb.mean():.3f} | {np.median(tb):.3f} |")
    print(f"{args.b} - {args.a} per frame: mean {d.mean():+.3f} ms (95 % bootstrap interval "
          f"{np.percentile(boot, 2.5):+.3f} .. {np.percentile(boot, 97.5):+.3f}), median {np.median(d):+.3f} ms; "
          f"ratio of the means {tb.mean() / ta.mean():.3f}, of the medians {np.median(tb) / np.median(ta):.3f}")


if __name__ == "__main__":
    main()
