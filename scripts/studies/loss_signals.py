"""Loss signals against silhouette-wrong frames: what a frame-level loss detector
could see. Each sequence is tracked from the truth at frame 0 without resets for its first
--frames frames with the `rbot track` defaults; at every frame, with the colour model as the
tracker left it, the script records the tracker's confidence and lost flag, the projected-silhouette
IoU of the tracked pose with the truth (rbot.bench.metrics.silhouette_iou; IoU < 0.9 is "wrong",
rbot.bench.report.IOU_WRONG), and the dense contrast of the whole silhouette
(rbot.bench.metrics.dense_contrast: mean foreground posterior inside minus outside, by ray casting
the mesh: more than the tracker itself can compute) at the tracked pose and at the truth.

It prints, per object and for all frames: the failed frames (5 cm / 5 deg, symmetry-aware with
--symmetry) and how many of them have a silhouette within IoU 0.9 of the truth's (misses no
silhouette shows), the silhouette-wrong frames, the share the lost flag
catches, the recall of each signal with its threshold set afterwards so that 2 % of the good frames
are flagged (the bar's false-alarm rate), its AUC, and the share of wrong frames on which the
tracked pose explains the frame at least as well as the truth (dense contrast within 0.02 of the
truth's or above): on those, no signal of the image under this colour model can prefer the truth.

Usage: .venv/bin/python scripts/studies/loss_signals.py ROOT [--frames 400] [--symmetry mug=z@-0.02465,0,0 ...]
       [--objects drill mug] [--variants a_regular ...]
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from rbot.bench.dataset import RbotDataset
from rbot.bench.metrics import dense_contrast, rbot_success
from rbot.bench.report import IOU_WRONG
from rbot.cli import make_tracker_factory
from rbot.cli.evaluate import make_scorer_factory, parse_symmetry
from rbot.config import TRACK_DEFAULTS


def track_sequence(tracker, ds, obj, variant, scorer, n_frames):
    """Rows (confidence, lost, iou, dense contrast tracked, dense contrast truth, success) of frames
    1..n-1; success by 5 cm / 5 deg, symmetry-aware where the scorer has a symmetry."""
    poses = ds.poses_of(obj, variant)
    tracker.reset(ds.frame(obj, variant, 0), poses[0])
    T, rows = poses[0], []
    for i in range(1, min(n_frames, len(poses))):
        frame = ds.frame(obj, variant, i)
        r = tracker.track(frame, T)
        T = r.T_camera_body
        s = scorer.score(T, poses[i], tracker.intrinsics)
        d = [dense_contrast(scorer.ray, P, scorer.points, tracker.intrinsics,
                            tracker.histograms.posterior, frame) for P in (T, poses[i])]
        ok = s["success_sym"] if "success_sym" in s else rbot_success(T, poses[i])
        rows.append((r.confidence, float(r.lost), s["iou"], *d, float(ok)))
    return rows


def auc(wrong_scores, good_scores):
    """P(a wrong frame scores above a good one), ties counted half (higher = more suspicious)."""
    from scipy.stats import mannwhitneyu

    return float(mannwhitneyu(wrong_scores, good_scores).statistic / (len(wrong_scores) * len(good_scores)))


def summarise(name, a, rate):
    conf, lost, iou, d_est, d_gt, success = a[np.isfinite(a[:, 2]) & np.isfinite(a[:, 3])].T
    wrong = iou < IOU_WRONG
    good = ~wrong
    failed = success < 0.5
    cells = [name, f"{len(iou)}", f"{failed.sum()}",
             f"{(failed & good).sum()} ({100 * (failed & good).sum() / max(failed.sum(), 1):.0f} %)", f"{wrong.sum()}"]
    if not wrong.any():
        return "| " + " | ".join(cells + ["-"] * 6) + " |"
    cells.append(f"{100 * lost[wrong].mean():.0f} % ({100 * lost[good].mean():.1f} %)")
    for s in (-conf, -d_est):  # higher = more suspicious
        thr = np.quantile(s[good], 1 - rate) if good.any() else -np.inf
        cells += [f"{100 * (s[wrong] > thr).mean():.0f} %", f"{auc(s[wrong], s[good]):.2f}" if good.any() else "-"]
    both = np.isfinite(d_gt) & wrong
    level = int((d_est[both] >= d_gt[both] - 0.02).sum())
    cells.append(f"{level} of {both.sum()} ({100 * level / both.sum():.0f} %)" if both.any() else "-")
    return "| " + " | ".join(cells) + " |"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--frames", type=int, default=400, help="frames per sequence, from frame 0")
    ap.add_argument("--false-alarms", type=float, default=0.02, help="share of good frames each threshold flags")
    ap.add_argument("--symmetry", action="append", default=[], metavar="OBJECT=AXIS[@X,Y,Z][:N]")
    ap.add_argument("--objects", nargs="+", default=None)
    ap.add_argument("--variants", nargs="+", default=["a_regular", "b_dynamiclight", "c_noisy", "d_occlusion"])
    args = ap.parse_args()
    if args.frames < 2:
        ap.error("--frames must be at least 2")
    if not 0 < args.false_alarms < 1:
        ap.error("--false-alarms must be in (0, 1)")
    ds = RbotDataset(args.root)
    factory = make_tracker_factory("srt3d", **TRACK_DEFAULTS)
    scorers = make_scorer_factory(symmetry=parse_symmetry(args.symmetry))
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, date "
          f"{time.strftime('%Y-%m-%d %H:%M')}. Command: `.venv/bin/python scripts/studies/loss_signals.py {args.root} "
          f"--frames {args.frames}{''.join(' --symmetry ' + s for s in args.symmetry)}`; variants {args.variants}")
    pct = f"{100 * args.false_alarms:g} %"
    print(f"\n| object | frames | failed (5 cm / 5 deg) | of them silhouette-right (IoU >= {IOU_WRONG}) | "
          f"silhouette-wrong (IoU < {IOU_WRONG}) | flagged lost (good frames flagged) | "
          f"confidence: recall at {pct} false alarms | AUC | dense contrast: recall at {pct} | AUC | "
          "tracked pose explains the frame as well as the truth |\n|---|---|---|---|---|---|---|---|---|---|---|")
    every = []
    for obj in args.objects or ds.objects:
        scorer = scorers(ds, obj)
        rows = []
        for v in args.variants:
            rows += track_sequence(factory(ds, obj, v), ds, obj, v, scorer, args.frames)
        every += rows
        print(summarise(obj, np.array(rows, dtype=float), args.false_alarms), flush=True)
    print(summarise("**all**", np.array(every, dtype=float), args.false_alarms))


if __name__ == "__main__":
    main()
