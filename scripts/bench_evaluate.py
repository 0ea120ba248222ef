"""Wall time of an evaluation run serially, in N worker processes and on a local Dask cluster,
and a check that all of them give the same poses.

Usage: .venv/bin/python scripts/bench_evaluate.py ROOT [--workers 2] [--variants a_regular ...]
       [--no-dask]
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from rbot.bench.evaluate import evaluate
from rbot.cli.evaluate import ScorerFactory, TrackerFactory
from rbot.config import TRACK_DEFAULTS


def timed(label, **kw):
    t0 = time.perf_counter()
    res = evaluate(TrackerFactory("srt3d", **TRACK_DEFAULTS), ARGS.root, variants=ARGS.variants, progress=False,
                   make_scorer=ScorerFactory(), **kw)
    dt = time.perf_counter() - t0
    print(f"{label}: {dt:.1f} s", flush=True)
    return res, dt


def same(a, b) -> bool:
    return all(ra.per_frame["success"] == rb.per_frame["success"]
               and all(np.array_equal(x, y) for x, y in zip(ra.per_frame["T_est"], rb.per_frame["T_est"]))
               for ra, rb in zip(a, b))


def main():
    global ARGS
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--variants", nargs="+", default=None)
    ap.add_argument("--no-dask", action="store_true")
    ARGS = ap.parse_args()
    timed("warm-up (template cache)", max_frames=2)
    serial, t1 = timed("serial")
    par, tn = timed(f"{ARGS.workers} worker processes", workers=ARGS.workers)
    rows = [("serial", t1, 1.0, True), (f"--workers {ARGS.workers}", tn, tn / t1, same(serial, par))]
    if not ARGS.no_dask:
        from distributed import LocalCluster

        with LocalCluster(n_workers=ARGS.workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None) as cluster:
            dask, td = timed(f"Dask LocalCluster, {ARGS.workers} workers", scheduler=cluster.scheduler_address)
        rows.append((f"--scheduler (LocalCluster, {ARGS.workers} workers)", td, td / t1, same(serial, dask)))
    n = sum(r.n_frames for r in serial)
    print(f"\nMachine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"date {time.strftime('%Y-%m-%d')}; {len(serial)} sequences, {n} frames, rbot track defaults, RBOT protocol")
    print("| execution | wall time (s) | vs serial | same poses as serial |\n|---|---|---|---|")
    for label, t, ratio, ok in rows:
        print(f"| {label} | {t:.1f} | {ratio:.2f}x | {'yes' if ok else 'NO'} |")


if __name__ == "__main__":
    main()
