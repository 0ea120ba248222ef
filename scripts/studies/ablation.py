"""Ablation of tracker options on one dataset: each configuration under the RBOT protocol and without
resets, with the symmetry-aware success, loss detection against the silhouette IoU and the cost of
lost frames.

Usage: .venv/bin/python scripts/studies/ablation.py ROOT [--variants ...] [--frame-step 1]
       [--symmetry mug=z@-0.02465,0,0]
       [--configs plain defaults ...] [--out table.md]
Configurations (TrackerConfig overrides) are named in CONFIGS below.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from rbot.bench.evaluate import evaluate
from rbot.bench.report import IOU_WRONG, loss_counts
from rbot.cli import make_tracker_factory
from rbot.cli.evaluate import make_scorer_factory, parse_symmetry
from rbot.config import TRACK_DEFAULTS

PR = {"motion.prediction": True, "recovery.enabled": True}
# "rbot track defaults": rbot.config.TRACK_DEFAULTS. BASIN: the defaults without the wide basin for fast
# frames, the restart and the search (prediction, recovery, normalised confidence with the reference
# separability, 16 bins), on which the rows of the wide-basin table are built. Options measured and not
# adopted were removed from TrackerConfig; their configurations run on commit ce12419.
NORM = {"confidence.normalised": True}
BASIN = {**PR, **NORM, "histograms.n_bins": 16, "confidence.reference_separability": True}
NO_SEARCH = {"search.every": 0}


def _wide(px, scales=(7, 5, 2, 2, 1), iterations=10):
    return {**BASIN, "motion.fast_px": px, "motion.fast_scales": scales, "motion.fast_iterations": iterations}


CONFIGS = {
    "plain": {},
    "plain, 16 bins": {"histograms.n_bins": 16},
    "plain, normalised confidence": NORM,
    "prediction + recovery": PR,
    "+ normalised confidence": {**PR, **NORM},
    "+ normalised confidence, 16 bins": {**PR, **NORM, "histograms.n_bins": 16},
    "+ normalised confidence, 16 bins, reference separability": BASIN,
    "+ normalised confidence, 16 bins, reference separability, lost below 0.6": {**BASIN,
                                                                                "confidence.lost_threshold": 0.6},
    "defaults, 10 correspondence iterations": {**BASIN, "optimizer.n_corr_iterations": 10},
    "defaults, scales 7 5 2 2 1": {**BASIN, "lines.scales": (7, 5, 2, 2, 1)},
    "defaults, scales 7 5 2 2 1, 10 correspondence iterations": {**BASIN, "lines.scales": (7, 5, 2, 2, 1),
                                                                 "optimizer.n_corr_iterations": 10},
    "defaults, wide basin above 20 px": _wide(20.0),
    "defaults, wide basin above 30 px": _wide(30.0),
    "defaults, wide basin above 40 px": _wide(40.0),
    "defaults, wide basin above 50 px": _wide(50.0),
    "defaults, wider basin (scales 9 7 5 2 1, 12 iterations) above 30 px": _wide(30.0, (9, 7, 5, 2, 1), 12),
    "rbot track defaults": dict(TRACK_DEFAULTS),
    "defaults without the restart and the search": {**TRACK_DEFAULTS, "restart.threshold": 0.0, **NO_SEARCH},
    "defaults without the search": {**TRACK_DEFAULTS, **NO_SEARCH},
    "defaults without the twins": {**TRACK_DEFAULTS, "search.twins": False},
    "defaults, restart below 0.8": {**TRACK_DEFAULTS, "restart.threshold": 0.8},
    "defaults, restart below 0.9": {**TRACK_DEFAULTS, "restart.threshold": 0.9},
    "defaults, search every 10 frames below 0.9": {**TRACK_DEFAULTS, "search.every": 10, "search.below": 0.9},
    "defaults, search every 10 frames below 0.95": {**TRACK_DEFAULTS, "search.every": 10, "search.below": 0.95},
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--variants", nargs="+", default=["a_regular", "b_dynamiclight", "c_noisy", "d_occlusion"])
    ap.add_argument("--frame-step", type=int, default=1)
    ap.add_argument("--symmetry", action="append", default=None,
                    help="OBJECT=AXIS[@X,Y,Z][:N] (repeatable; default mug=z@-0.02465,0,0: the bundled mug's "
                         "cylinder axis)")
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
