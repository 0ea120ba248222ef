"""Calibrate the `lost` threshold: label each frame failed or not by the 5 cm / 5 deg rule and
report, per threshold, the fraction of failures flagged lost and of good frames wrongly flagged.

Usage: .venv/bin/python scripts/studies/calibrate_confidence.py RESULTS_DIR [RESULTS_DIR ...]
       [--out docs/confidence.png]
RESULTS_DIR: folders written by `rbot evaluate` (their per_frame.csv). Best read from runs with the
no-reset protocol (--no-resets), where failures last, or the RBOT protocol, where each failure is
one frame.
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np


def load(dirs):
    conf, fail, obj = [], [], []
    for d in dirs:
        with open(Path(d) / "per_frame.csv") as fh:
            for row in csv.DictReader(fh):
                if row["variant"] == "d_occlusion_modeled":
                    continue
                conf.append(float(row["confidence"]))
                fail.append(row["success"] == "0")
                obj.append(row["object"])
    return np.array(conf), np.array(fail), np.array(obj)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dirs", nargs="+")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    conf, fail, obj = load(args.dirs)
    thr = np.linspace(0, 1, 101)
    flagged_fail = np.array([(conf[fail] < t).mean() if fail.any() else np.nan for t in thr])
    flagged_good = np.array([(conf[~fail] < t).mean() for t in thr])
    print(f"{len(conf)} frames, {fail.sum()} failures")
    print("| threshold | failures flagged lost (%) | good frames flagged lost (%) |\n|---|---|---|")
    for t in (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.75, 0.8, 0.85, 0.9):
        k = int(round(t * 100))
        print(f"| {t:.2f} | {100 * flagged_fail[k]:.1f} | {100 * flagged_good[k]:.1f} |")
    from rbot.tracker import TrackerConfig

    t = TrackerConfig().confidence.lost_threshold
    print(f"\nper object at the default confidence.lost_threshold {t}:\n"
          "| object | failures | flagged lost (%) | good frames "
          "flagged (%) |\n|---|---|---|---|")
    for o in np.unique(obj):
        m = obj == o
        ff = (conf[m & fail] < t).mean() if (m & fail).any() else float("nan")
        print(f"| {o} | {(m & fail).sum()} | {100 * ff:.1f} | {100 * (conf[m & ~fail] < t).mean():.1f} |")
    if args.out:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.plot(thr, 100 * flagged_fail, label="failures flagged lost")
        ax.plot(thr, 100 * flagged_good, label="good frames flagged lost")
        ax.axhline(90, color="tab:blue", ls=":", lw=0.8)
        ax.axhline(5, color="tab:orange", ls=":", lw=0.8)
        ax.set_xlabel("lost_threshold on confidence")
        ax.set_ylabel("%")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.out, dpi=110)


if __name__ == "__main__":
    main()
