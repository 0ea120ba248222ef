"""Time per frame of the plain method, the previous and the current `rbot track` defaults, alone on the
machine (RBOT protocol; the first 20 frames of every run are not counted; two passes).

Usage: .venv/bin/python scripts/bench_defaults.py ROOT [--variants a_regular c_noisy]
"""
import argparse

import numpy as np

from rbot.bench.protocol import evaluate
from rbot.cli import make_tracker_factory
from rbot.config import TRACK_DEFAULTS

CONFIGS = {"plain": {}, "prediction + recovery (previous defaults)": dict(motion_prediction=True, recovery=True),
           "rbot track defaults": dict(TRACK_DEFAULTS)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--variants", nargs="+", default=["a_regular", "c_noisy"])
    args = ap.parse_args()
    for rep in range(2):
        for name, ov in CONFIGS.items():
            res = evaluate(make_tracker_factory("srt3d", **ov), args.root, variants=args.variants, progress=False)
            ms = np.concatenate([np.array(r.per_frame["ms"][20:]) for r in res])
            print(f"pass {rep + 1} | {name} | median {np.median(ms):.2f} | mean {ms.mean():.2f} | "
                  f"p95 {np.percentile(ms, 95):.2f} ms", flush=True)


if __name__ == "__main__":
    main()
