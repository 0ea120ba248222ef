"""Runs without resets cut short: each sequence tracked from the truth at frames 0, L, 2L, ... for L
frames each (default L = 200), so that one loss costs at most L frames and a configuration is
judged over many runs instead of a few chaotic whole ones; with --resets, the RBOT protocol
instead (reset to the truth after every failure), with the median rotation and translation errors.
Success is 5 cm / 5 deg; objects given with --symmetry by the symmetry-aware rotation error.

Usage: .venv/bin/python scripts/bench_short_runs.py ROOT [--length 200] [--resets] [--set FIELD=VALUE ...]
       [--variants a_regular b_dynamiclight c_noisy d_occlusion] [--symmetry mug=z@-0.02465,0,0 ...]
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from rbot.bench.dataset import RbotDataset
from rbot.bench.metrics import pose_errors, symmetric_pose_errors
from rbot.cli import make_tracker_factory
from rbot.cli.evaluate import parse_settings, parse_symmetry
from rbot.config import TRACK_DEFAULTS


def run(tracker, ds, obj, variant, first, last, axis, resets):
    """Frames first+1..last-1 tracked from the truth at `first`: (success (n,), rotation deg (n,),
    translation m (n,))."""
    poses = ds.poses_of(obj, variant)
    tracker.reset(ds.frame(obj, variant, first), poses[first])
    T, ok, e_r, e_t = poses[first], [], [], []
    for i in range(first + 1, last):
        frame = ds.frame(obj, variant, i)
        T = tracker.track(frame, T).T_camera_body
        t, r = pose_errors(T, poses[i]) if axis is None else symmetric_pose_errors(T, poses[i], *axis)
        ok.append(t <= 0.05 and r <= 5.0)
        e_r.append(r)
        e_t.append(t)
        if resets and not ok[-1]:
            tracker.reset(frame, poses[i])
            T = poses[i]
    return np.array(ok), np.array(e_r), np.array(e_t)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--length", type=int, default=200, help="frames per run (without --resets)")
    ap.add_argument("--resets", action="store_true", help="the RBOT protocol over whole sequences instead")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                    help="a TrackerConfig parameter on top of the rbot track defaults, e.g. motion.fast_px=0 "
                         "(repeatable)")
    ap.add_argument("--variants", nargs="+", default=["a_regular", "b_dynamiclight", "c_noisy", "d_occlusion"])
    ap.add_argument("--symmetry", action="append", default=[], metavar="OBJECT=AXIS[@X,Y,Z][:N]")
    ap.add_argument("--objects", nargs="+", default=None)
    args = ap.parse_args()
    if args.length < 2:
        ap.error("--length must be at least 2 frames")
    ds = RbotDataset(args.root)
    symmetry = parse_symmetry(args.symmetry)
    factory = make_tracker_factory("srt3d", **dict(TRACK_DEFAULTS, **parse_settings(args.set)))
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, date "
          f"{time.strftime('%Y-%m-%d %H:%M')}. Command: `.venv/bin/python scripts/bench_short_runs.py {args.root}"
          f"{' --resets' if args.resets else f' --length {args.length}'}{''.join(' --set ' + s for s in args.set)}"
          f"{''.join(' --symmetry ' + s for s in args.symmetry)}`; variants {args.variants}")
    print("| object | runs | success | rotation error median (deg) | translation error median (cm) |\n"
          "|---|---|---|---|---|")
    every = [[], [], []]
    for obj in args.objects or ds.objects:
        got, n_runs = [[], [], []], 0
        for v in args.variants:
            n = len(ds.poses_of(obj, v))
            starts = [0] if args.resets else range(0, n - 1, args.length)
            for s in starts:
                last = n if args.resets else min(n, s + args.length)
                for acc, x in zip(got, run(factory(ds, obj, v), ds, obj, v, s, last, symmetry.get(obj), args.resets)):
                    acc.append(x)
                n_runs += 1
        ok, e_r, e_t = (np.concatenate(a) for a in got)
        for acc, x in zip(every, (ok, e_r, e_t)):
            acc.append(x)
        print(f"| {obj}{' (symmetric)' if obj in symmetry else ''} | {n_runs} | {100 * ok.mean():.1f} % | "
              f"{np.median(e_r):.2f} | {100 * np.median(e_t):.2f} |", flush=True)
    ok, e_r, e_t = (np.concatenate(a) for a in every)
    print(f"| **all** | | **{100 * ok.mean():.1f} %** of {len(ok)} frames | {np.median(e_r):.2f} | "
          f"{100 * np.median(e_t):.2f} |")


if __name__ == "__main__":
    main()
