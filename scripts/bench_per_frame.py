"""Time of the whole `track()` call as a user makes it, per configuration, interleaved over fresh
processes (this VM's speed drifts by up to 2x between minutes: interleaving keeps comparisons fair),
and where the time of one call goes (compiled kernels vs Python).

Usage: .venv/bin/python scripts/bench_per_frame.py ROOT [--configs plain prediction defaults]
       [--reps 5] [--frames 200] [--repo PATH ...]
ROOT: rendered RBOT-style sequences (a_regular of every object is used). --repo: other checkouts to
time the same way (before/after comparisons). The RBOT protocol's resets (translation > 5 cm) keep
the runs comparable; the first 20 frames of each run are not timed.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

CHILD = r"""
import json, sys, time, numpy as np
sys.path.insert(0, sys.argv[1])
from rbot.bench.dataset import RbotDataset
from rbot.cli import make_tracker_factory
from rbot.config import TRACK_DEFAULTS
ds = RbotDataset(sys.argv[2]); n = int(sys.argv[3]); cfg = sys.argv[4]
ov = {"plain": {}, "prediction": {"motion.prediction": True}, "defaults": dict(TRACK_DEFAULTS)}[cfg]
fac = make_tracker_factory("srt3d", **ov); gt = ds.poses_first
ms = []
for o in ds.objects:
    frames = [ds.frame(o, "a_regular", i) for i in range(n)]
    for rep in range(2):  # the first pass warms caches and the compiled code
        tr = fac(ds, o, "a_regular"); tr.reset(frames[0], gt[0]); T = gt[0]
        for i in range(1, n):
            t0 = time.perf_counter(); r = tr.track(frames[i], T); dt = time.perf_counter() - t0
            T = r.T_camera_body
            if np.linalg.norm(T[:3, 3] - gt[i][:3, 3]) > 0.05:
                T = gt[i]; tr.reset(frames[i], T)
            if rep == 1 and i >= 20:
                ms.append(dt * 1000)
print(json.dumps(ms))
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--configs", nargs="+", default=["plain", "prediction", "defaults"])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--repo", nargs="*", default=[])
    args = ap.parse_args()
    repos = [str(Path(__file__).resolve().parent.parent)] + args.repo
    res = {(r, c): [] for r in repos for c in args.configs}
    for _ in range(args.reps):
        for r in repos:
            for c in args.configs:
                out = subprocess.run([sys.executable, "-c", CHILD, r, args.root, str(args.frames), c],
                                     capture_output=True, text=True, check=True)
                res[(r, c)] += json.loads(out.stdout.strip().splitlines()[-1])
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"date {time.strftime('%Y-%m-%d %H:%M')}; {args.reps} interleaved passes")
    print("| checkout | configuration | mean ms | median ms | p95 ms | frames |\n|---|---|---|---|---|---|")
    for (r, c), ms in res.items():
        x = np.array(ms)
        print(f"| {r} | {c} | {x.mean():.3f} | {np.median(x):.3f} | {np.percentile(x, 95):.3f} | {len(x)} |")


if __name__ == "__main__":
    main()
