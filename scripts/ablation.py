"""Ablation of tracker options on one dataset: each configuration under the RBOT protocol and without
resets, with the symmetry-aware success, loss detection against the silhouette IoU and the cost of
lost frames.

Usage: .venv/bin/python scripts/ablation.py ROOT [--variants ...] [--frame-step 1] [--symmetry mug=z@-0.02465,0,0]
       [--configs plain defaults ...] [--out table.md]
Configurations (TrackerConfig overrides) are named in CONFIGS below.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from rbot.bench.protocol import evaluate
from rbot.bench.report import IOU_WRONG, loss_counts
from rbot.cli import make_tracker_factory
from rbot.cli.evaluate import make_scorer_factory, parse_symmetry
from rbot.config import TRACK_DEFAULTS

PR = dict(motion_prediction=True, recovery=True)
# "defaults" below: rbot track's defaults (rbot.config.TRACK_DEFAULTS); PREVIOUS: the defaults before the
# wide basin for fast frames (PR, normalised confidence with the reference separability, 16 bins), on
# which the rows measured then are built
PREVIOUS = dict(PR, normalised_confidence=True, n_bins=16, reference_separability=True)
CONFIGS = {
    "plain": {},
    "plain, 16 bins": dict(n_bins=16),
    "plain, normalised confidence": dict(normalised_confidence=True),
    "prediction + recovery": PR,
    "+ normalised confidence": dict(PR, normalised_confidence=True),
    "+ normalised confidence, 16 bins": dict(PR, normalised_confidence=True, n_bins=16),
    "+ normalised confidence, global search": dict(PR, normalised_confidence=True, global_search=True),
    "+ normalised confidence, 16 bins, global search": dict(PR, normalised_confidence=True, n_bins=16,
                                                            global_search=True),
    "+ normalised confidence, 16 bins, reference separability": PREVIOUS,
    "defaults, 10 correspondence iterations": dict(PREVIOUS, n_corr_iterations=10),
    "defaults, scales 7 5 2 2 1": dict(PREVIOUS, scales=(7, 5, 2, 2, 1)),
    "defaults, scales 7 5 2 2 1, 10 correspondence iterations": dict(PREVIOUS, scales=(7, 5, 2, 2, 1),
                                                                     n_corr_iterations=10),
    "+ normalised confidence, 16 bins, reference separability, lost below 0.6": dict(PREVIOUS, lost_threshold=0.6),
    "defaults, wide basin above 30 px": dict(PREVIOUS, fast_motion_px=30.0, fast_motion_scales=(7, 5, 2, 2, 1),
                                             fast_motion_iterations=10),
    "defaults, wide basin above 40 px": dict(PREVIOUS, fast_motion_px=40.0, fast_motion_scales=(7, 5, 2, 2, 1),
                                             fast_motion_iterations=10),
    "defaults, wide basin above 50 px": dict(PREVIOUS, fast_motion_px=50.0, fast_motion_scales=(7, 5, 2, 2, 1),
                                             fast_motion_iterations=10),
    "defaults, wide basin above 20 px": dict(PREVIOUS, fast_motion_px=20.0, fast_motion_scales=(7, 5, 2, 2, 1),
                                             fast_motion_iterations=10),
    "defaults, wider basin (scales 9 7 5 2 1, 12 iterations) above 30 px": dict(
        PREVIOUS, fast_motion_px=30.0, fast_motion_scales=(9, 7, 5, 2, 1), fast_motion_iterations=12),
    "rbot track defaults": dict(TRACK_DEFAULTS),
    "defaults without the restart (the fourth session's)": dict(TRACK_DEFAULTS, restart_threshold=0.0, search_every=0),
    "defaults without the search (the fifth session's)": dict(TRACK_DEFAULTS, search_every=0),
    "defaults without the twins (the sixth session's)": dict(TRACK_DEFAULTS, search_twins=False),
    "defaults + the mean pose of the last 2 iterations on frames >= 0.9": dict(TRACK_DEFAULTS, average_last=2),
    "defaults + the mean of the last 2 iterations ungated": dict(TRACK_DEFAULTS, average_last=2,
                                                               average_min_confidence=0.0),
    "defaults + the mean of the last 4 iterations ungated": dict(TRACK_DEFAULTS, average_last=4,
                                                              average_min_confidence=0.0),
    "defaults + the global Newton step only in the last iteration": dict(TRACK_DEFAULTS, global_only_last=1),
    "defaults + the global Newton step only in the last 2 iterations": dict(TRACK_DEFAULTS, global_only_last=2),
    "defaults, prior 500 / 50000": dict(TRACK_DEFAULTS, prior_rotation=500.0, prior_translation=50000.0),
    "defaults, prior 2000 / 200000": dict(TRACK_DEFAULTS, prior_rotation=2000.0, prior_translation=200000.0),
    "defaults, prior 4000 / 400000": dict(TRACK_DEFAULTS, prior_rotation=4000.0, prior_translation=400000.0),
    "defaults, prior 10000 / 1000000": dict(TRACK_DEFAULTS, prior_rotation=10000.0, prior_translation=1000000.0),
    "defaults, second opinion below 0.7": dict(TRACK_DEFAULTS, doubt_threshold=0.7),
    "defaults, second opinion below 0.8": dict(TRACK_DEFAULTS, doubt_threshold=0.8),
    "defaults, restart below 0.8": dict(TRACK_DEFAULTS, restart_threshold=0.8),
    "defaults, restart below 0.85": dict(TRACK_DEFAULTS, restart_threshold=0.85),
    "defaults, restart below 0.85, every start": dict(TRACK_DEFAULTS, restart_threshold=0.85, restart_min_px=0.0),
    "defaults, restart below 0.85, predicted 5 px or more": dict(TRACK_DEFAULTS, restart_threshold=0.85,
                                                                 restart_min_px=5.0),
    "defaults, restart below 0.9": dict(TRACK_DEFAULTS, restart_threshold=0.9),
    "defaults, restart also on a drop of 0.03": dict(TRACK_DEFAULTS, restart_drop=0.03),
    "defaults, restart also on a drop of 0.06": dict(TRACK_DEFAULTS, restart_drop=0.06),
    "defaults, search every 10 frames below 0.9": dict(TRACK_DEFAULTS, search_every=10, search_below=0.9),
    "defaults, search every 5 frames below 0.9": dict(TRACK_DEFAULTS, search_every=5, search_below=0.9),
    "defaults, search every 10 frames below 0.95": dict(TRACK_DEFAULTS, search_every=10, search_below=0.95),
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--variants", nargs="+", default=["a_regular", "b_dynamiclight", "c_noisy", "d_occlusion"])
    ap.add_argument("--frame-step", type=int, default=1)
    ap.add_argument("--symmetry", action="append", default=None, help="OBJECT=AXIS[@X,Y,Z][:N] (repeatable; default mug=z@-0.02465,0,0: the bundled mug's cylinder axis)")
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS))
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    args.symmetry = args.symmetry or ["mug=z@-0.02465,0,0"]  # (append to a default list would keep the default too)
    scorer = make_scorer_factory(None, parse_symmetry(args.symmetry))
    rows = ["| configuration | RBOT protocol (%) | symmetry-aware (%) | no resets (%) | no resets, "
            "symmetry-aware (%) | losses | really wrong frames flagged (%) | good frames flagged (%) "
            "| median ms | p95 ms | lost frames p95 ms |", "|---" * 11 + "|"]
    for name in args.configs:
        ov = CONFIGS[name]
        out = {}
        for resets in (True, False):
            res = evaluate(make_tracker_factory("srt3d", **ov), args.root, variants=args.variants,
                           frame_step=args.frame_step, progress=False, resets=resets, make_scorer=scorer)
            succ = np.concatenate([np.array(r.per_frame["success"]) for r in res])
            sym = np.concatenate([np.array(r.per_frame.get("success_sym", r.per_frame["success"])) for r in res])
            lost = np.concatenate([np.array(r.per_frame["lost"]) for r in res])
            ms = np.concatenate([np.array(r.per_frame["ms"]) for r in res])
            c = sum(loss_counts(res).values())
            out[resets] = dict(succ=100 * succ.mean(), sym=100 * sym.mean(), losses=sum(r.resets for r in res),
                               recall=100 * c[1] / max(c[0], 1), false=100 * c[3] / max(c[2], 1), n_wrong=c[0],
                               med=np.median(ms), p95=np.percentile(ms, 95),
                               lost_p95=np.percentile(ms[lost], 95) if lost.any() else float("nan"))
            print(name, "RBOT" if resets else "no-reset", out[resets], flush=True)
        a, b = out[True], out[False]
        rows.append(f"| {name} | {a['succ']:.1f} | {a['sym']:.1f} | {b['succ']:.1f} | {b['sym']:.1f} | {b['losses']} | "
                    f"{b['recall']:.0f} % of {b['n_wrong']} | {b['false']:.1f} | {a['med']:.2f} | {a['p95']:.2f} | "
                    f"{b['lost_p95']:.1f} |")
    text = (f"Dataset {args.root}, variants {' '.join(args.variants)}, frame step {args.frame_step}; symmetry "
            f"{' '.join(args.symmetry)}; really wrong = silhouette IoU < {IOU_WRONG} (no-reset runs); time per "
            "frame from the RBOT-protocol runs, lost frames from the no-reset runs.\n\n" + "\n".join(rows) + "\n")
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
