"""Why does a run fail? For each failed frame (RBOT protocol) report whether translation or
rotation failed, the axis of the rotation error in the body frame, the inter-frame motion there,
and how the confidence of failed and good frames compare.

Usage: .venv/bin/python scripts/studies/analyse_failures.py ROOT OBJECT [--variant a_regular] [--preset srt3d]
       [--axis 0 0 1]   (a body axis to compare the rotation-error axis with, e.g. a symmetry axis)
"""
from __future__ import annotations

import argparse

import numpy as np

from rbot.bench.dataset import RbotDataset
from rbot.bench.protocol import RecordingTracker, run_sequence
from rbot.cli import make_tracker_factory
from rbot.geometry import log_so3


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("object")
    ap.add_argument("--variant", default="a_regular")
    ap.add_argument("--preset", default="srt3d")
    ap.add_argument("--axis", nargs=3, type=float, default=None)
    args = ap.parse_args()
    ds = RbotDataset(args.root)
    k = RecordingTracker(make_tracker_factory(args.preset)(ds, args.object, args.variant))
    r = run_sequence(k, ds, args.object, args.variant)
    gt = ds.poses_first
    succ = np.array(r.per_frame["success"])
    frames = np.array(r.per_frame["frame"])
    et = np.array(r.per_frame["translation_error_m"]) * 1000
    conf = np.array([x.confidence for x in k.results])
    fail = ~succ
    print(f"{args.object}/{args.variant}: success {100 * succ.mean():.1f} %, {fail.sum()} failures")
    print(f"  failures by rotation only: {(fail & (et <= 50)).sum()}, "
          f"by translation (> 5 cm): {(fail & (et > 50)).sum()}")
    step_t = np.linalg.norm(gt[frames, :3, 3] - gt[frames - 1, :3, 3], axis=1) * 1000
    rel = np.einsum("nji,njk->nik", gt[frames - 1, :3, :3], gt[frames, :3, :3])
    step_r = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    print(f"  inter-frame motion at failures: {step_t[fail].mean():.1f} mm / {step_r[fail].mean():.1f} deg "
          f"(all frames {step_t.mean():.1f} mm / {step_r.mean():.1f} deg)")
    border = [(x.n_valid_lines < 150) for x in k.results]
    print(f"  failures with < 150 valid lines (border / occlusion): {np.sum(np.array(border) & fail)}")
    print(f"  confidence: failed frames median {np.median(conf[fail]):.2f}, good frames {np.median(conf[succ]):.2f}")
    if args.axis is not None:
        a = np.array(args.axis) / np.linalg.norm(args.axis)
        align = []
        for i, res in zip(frames[fail], np.array(k.results, dtype=object)[fail]):
            dR = gt[i, :3, :3].T @ res.T_camera_body[:3, :3]  # body-frame rotation error
            w = log_so3(dR)
            if np.linalg.norm(w) > 1e-9:
                align.append(abs(w @ a) / np.linalg.norm(w))
        align = np.array(align)
        print(f"  rotation-error axis vs body axis {args.axis}: median |cos| {np.median(align):.2f}, "
              f"{100 * (align > 0.9).mean():.0f} % of failures within 26 deg of it")


if __name__ == "__main__":
    main()
