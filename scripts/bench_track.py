"""Per-frame tracking time split by stage, with success rate beside it (RBOT protocol).

Usage: .venv/bin/python scripts/bench_track.py ROOT [--objects drill mug] [--variants a_regular]
       [--frames 300] [--presets srt3d icg] [--backends numba numpy] [--out docs/bench_track.md]
Times exclude image loading; the first 20 frames of every run are warm-up and not counted.
Total times come from a plain run; the stage split from a second run with per-stage timers
(which also disables the fused compiled loop, so its stages add up to a little more).
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
import time
from pathlib import Path

import numpy as np

from rbot.backends import make_backend
from rbot.bench.dataset import RbotDataset
from rbot.bench.protocol import RecordingTracker, run_sequence
from rbot.cli import make_tracker_factory

WARMUP = 20


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--objects", nargs="+", default=None)
    ap.add_argument("--variants", nargs="+", default=["a_regular"])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--presets", nargs="+", default=["srt3d", "icg"])
    ap.add_argument("--backends", nargs="+", default=["numba", "numpy"])
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    ds = RbotDataset(args.root)
    objects = args.objects or ds.objects
    stages = ["lines", "optimisation", "confidence", "colour_model"]
    rows = []
    for backend in args.backends:
        for preset in args.presets:
            factory = make_tracker_factory(preset)
            totals, per_stage, succ = [], {s: [] for s in stages}, []
            t_compile = None
            for obj in objects:
                for v in args.variants:
                    tr = factory(ds, obj, v)
                    tr.backend = make_backend(backend)
                    if backend == "numba" and t_compile is None:
                        t0 = time.perf_counter()
                        tr.reset(ds.frame(obj, v, 0), ds.poses_first[0])
                        tr.track(ds.frame(obj, v, 1), ds.poses_first[0])
                        t_compile = time.perf_counter() - t0
                    r = run_sequence(tr, ds, obj, v, max_frames=args.frames)  # timed as users run it
                    succ.append(r.success_5)
                    totals += r.per_frame["ms"][WARMUP:]
                    tr2 = factory(ds, obj, v)
                    tr2.backend = make_backend(backend)
                    tr2.profile = True  # a second pass with per-stage timers (per-iteration path)
                    p = RecordingTracker(tr2)
                    run_sequence(p, ds, obj, v, max_frames=args.frames)
                    for st in (res.timings_ms for res in p.results[WARMUP:]):
                        for s in stages:
                            per_stage[s].append(st.get(s, 0.0))
            row = {"backend": backend, "preset": preset, "success": 100 * np.mean(succ),
                   "median": np.median(totals), "p95": np.percentile(totals, 95),
                   **{s: np.median(per_stage[s]) for s in stages}, "first_call_s": t_compile}
            rows.append(row)
            print(row, flush=True)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    lines = [f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
             f"date {time.strftime('%Y-%m-%d')}; one body, one thread (numba kernels are single-threaded).",
             f"Command: `.venv/bin/python scripts/bench_track.py {args.root} --frames {args.frames} "
             f"--variants {' '.join(args.variants)}" + (f" --objects {' '.join(objects)}`" if args.objects else "`"),
             f"Sequences: {', '.join(objects)} x {', '.join(args.variants)}, {args.frames} frames each, "
             f"first {WARMUP} frames of each run not timed. Peak RSS of the benchmark process: {rss:.0f} MB.", "",
             "| backend | preset | success 5cm/5deg (%) | median ms | p95 ms | lines | optimisation | confidence "
             "| colour model | first call (s) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        fc = f"{r['first_call_s']:.1f}" if r["first_call_s"] is not None else "-"
        lines.append(f"| {r['backend']} | {r['preset']} | {r['success']:.1f} | {r['median']:.2f} | {r['p95']:.2f} | "
                     f"{r['lines']:.2f} | {r['optimisation']:.2f} | {r['confidence']:.2f} | {r['colour_model']:.2f} | "
                     f"{fc} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
