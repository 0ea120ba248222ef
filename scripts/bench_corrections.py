"""Late corrections: no resets, the `rbot track` defaults, and the true pose of frame
i - DELAY fed to Tracker.correct at frames i = START, START + EVERY, ... (a slow 6-D estimator that
answers DELAY frames late, every EVERY frames). Reports per object the share of frames within 5 cm /
5 deg (objects given with --symmetry by the symmetry-aware rotation error), corrections applied /
refused, and the cost of a correction call.

Usage: .venv/bin/python scripts/bench_corrections.py ROOT [--delay 10] [--every 30] [--force] [--always-retrack]
       [--correction-frames N] [--set SECTION.FIELD=VALUE ...] [--variants a_regular b_dynamiclight c_noisy d_occlusion]
       [--symmetry mug=z ...] [--frames N]
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from rbot import corrections
from rbot.bench.dataset import RbotDataset
from rbot.bench.metrics import pose_errors, symmetric_pose_errors
from rbot.cli import make_tracker_factory
from rbot.cli.evaluate import parse_settings, parse_symmetry
from rbot.config import TRACK_DEFAULTS


def run(factory, ds, obj, variant, delay, every, force, axis, n_frames=None, corrections=True, first=None):
    """One no-reset run: (per-frame success (N-1,), applied, refused, correction ms list, ms of the
    corrections that re-tracked)."""
    poses = ds.poses_of(obj, variant)
    n = len(poses) if n_frames is None else min(n_frames, len(poses))
    tracker = factory(ds, obj, variant)
    tracker.reset(ds.frame(obj, variant, 0), poses[0])
    T = poses[0]
    ok, cost, cost_rt, applied, refused = [], [], [], 0, 0
    start = delay + every if first is None else first  # the first frame at which a correction arrives
    for i in range(1, n):
        T = tracker.track(ds.frame(obj, variant, i), T).T_camera_body
        if corrections and i >= start and (i - start) % every == 0:
            t0 = time.perf_counter()
            c = tracker.correct(poses[i - delay], i - delay, force=force)
            cost.append(1000 * (time.perf_counter() - t0))
            if c.retracked:
                cost_rt.append(cost[-1])
            applied += c.applied
            refused += not c.applied
            T = c.T_camera_body
        e_t, e_r = pose_errors(T, poses[i]) if axis is None else symmetric_pose_errors(T, poses[i], *axis)
        ok.append(e_t <= 0.05 and e_r <= 5.0)
    return np.array(ok), applied, refused, cost, cost_rt


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--delay", type=int, default=10)
    ap.add_argument("--every", type=int, default=30)
    ap.add_argument("--first", type=int, default=None,
                    help="the frame at which the first correction arrives (default delay + every); other values "
                         "give other schedules of the same frames, to average out the chaos of runs without resets")
    ap.add_argument("--force", action="store_true")
    ap.add_argument("--correction-frames", type=int, default=0,
                    help="corrections.kept_frames: frames kept to re-track from a correction")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--always-retrack", action="store_true",
                    help="no correction is 'trusted' (rbot.corrections.TRUSTED_M / TRUSTED_DEG set to 0): every one "
                         "takes the re-tracking path, to time it on ~100 corrections instead of ~10 (changes the "
                         "poses: the shares it prints are not the defaults')")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                    help="a TrackerConfig parameter on top of the rbot track defaults, e.g. motion.fast_px=0 "
                         "(repeatable)")
    ap.add_argument("--variants", nargs="+", default=["a_regular", "b_dynamiclight", "c_noisy", "d_occlusion"])
    ap.add_argument("--symmetry", action="append", default=[], metavar="OBJECT=AXIS[@X,Y,Z][:N]")
    ap.add_argument("--objects", nargs="+", default=None, help="only these objects (default: all)")
    args = ap.parse_args()
    if args.first is not None and args.first < args.delay:
        ap.error(f"--first {args.first}: the first correction is for frame first - delay, so --first must be "
                 ">= --delay")
    if args.always_retrack:
        corrections.TRUSTED_M = corrections.TRUSTED_DEG = 0.0
    ds = RbotDataset(args.root)
    symmetry = parse_symmetry(args.symmetry)
    kept = {"corrections.kept_frames": args.correction_frames}
    factory = make_tracker_factory("srt3d", **dict(TRACK_DEFAULTS, **kept,
                                                   **parse_settings(args.set)))
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, date "
          f"{time.strftime('%Y-%m-%d %H:%M')}. Command: `.venv/bin/python scripts/bench_corrections.py {args.root} "
          f"--delay {args.delay} --every {args.every}{'' if args.first is None else f' --first {args.first}'} "
          f"--correction-frames {args.correction_frames}"
          f"{' --force' if args.force else ''}{' --always-retrack' if args.always_retrack else ''}"
          f"{''.join(' --set ' + s for s in args.set)}"
          f"{''.join(' --symmetry ' + s for s in args.symmetry)}`; variants {args.variants}")
    print("| object | no corrections | with corrections | applied / refused | cost per correction median / max (ms) | "
          "re-tracking ones: count, median / max (ms) |\n|---|---|---|---|---|---|")
    all_plain, all_corr, all_cost, all_rt = [], [], [], []
    for obj in args.objects or ds.objects:
        plain, corr, cost, rt, app, ref = [], [], [], [], 0, 0
        for v in args.variants:
            axis = symmetry.get(obj)
            plain.append(run(factory, ds, obj, v, args.delay, args.every, args.force, axis, args.frames,
                             corrections=False)[0])
            ok, a, r, c, c_rt = run(factory, ds, obj, v, args.delay, args.every, args.force, axis, args.frames,
                                    first=args.first)
            corr.append(ok)
            cost += c
            rt += c_rt
            app, ref = app + a, ref + r
        p, q = np.concatenate(plain), np.concatenate(corr)
        all_plain.append(p)
        all_corr.append(q)
        all_cost += cost
        all_rt += rt
        print(f"| {obj}{' (symmetric)' if obj in symmetry else ''} | {100 * p.mean():.1f} % | {100 * q.mean():.1f} % | "
              f"{app} / {ref} | {np.median(cost):.2f} / {max(cost):.2f} | {_spread(rt)} |")
    p, q = np.concatenate(all_plain), np.concatenate(all_corr)
    print(f"| **all** | {100 * p.mean():.1f} % | **{100 * q.mean():.1f} %** | | {np.median(all_cost):.2f} / "
          f"{max(all_cost):.2f} | {_spread(all_rt)} |")


def _spread(ms) -> str:
    return f"{len(ms)}, {np.median(ms):.2f} / {max(ms):.2f}" if ms else "0"


if __name__ == "__main__":
    main()
