"""Success and confidence against image noise: sigma 0, 10, 25, 40 grey levels, blur after or before the noise.

Usage: .venv/bin/python scripts/studies/noise_study.py WORKDIR [--frames 300] [--out docs/results/noise]
Renders (once, resumable) the c_noisy variant of the bundled meshes for every condition into
WORKDIR/<condition>, runs the RBOT protocol with the plain SRT3D preset and with the `rbot track`
defaults (and with the previous defaults, prediction + recovery), and writes a table (noise.md) and a plot
(noise.png): success
rate, median confidence at correct poses (RBOT success frames) and the share of correct frames
flagged lost.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from rbot.bench.evaluate import evaluate
from rbot.cli import BUNDLED, centred_body, make_tracker_factory
from rbot.config import TRACK_DEFAULTS

CONDITIONS = [(0.0, "noise_then_blur")] + [(s, o) for s in (10.0, 25.0, 40.0)
                                           for o in ("noise_then_blur", "blur_then_noise")]
BLUR = 1.0
CONFIGS = {"plain SRT3D": {}, "prediction + recovery (rbot track before)": {"motion.prediction": True,
                                                                          "recovery.enabled": True},
           "rbot track defaults": dict(TRACK_DEFAULTS)}


def render(root: Path, sigma: float, order: str, frames: int):
    from rbot.bench.sequence import SequenceSpec, write_sequence

    bodies = {p.stem: centred_body(p, "m", True, p.stem) for p in sorted(BUNDLED.glob("*.obj"))}
    occ = centred_body(BUNDLED / "lbracket.obj", "m", True)
    write_sequence(root, bodies, occ, SequenceSpec(n_frames=frames + 1, variants=("c_noisy",), noise_sigma=sigma,
                                                   blur_sigma=BLUR, noise_order=order), progress=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("workdir")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--out", default="docs/results/noise")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for sigma, order in CONDITIONS:
        root = Path(args.workdir) / f"sigma{sigma:g}-{order}"
        render(root, sigma, order, args.frames)
        for name, overrides in CONFIGS.items():
            res = evaluate(make_tracker_factory("srt3d", **overrides), root, variants=["c_noisy"], progress=False)
            conf = np.concatenate([np.array(r.per_frame["confidence"])[np.array(r.per_frame["success"])] for r in res])
            lost = np.concatenate([np.array(r.per_frame["lost"])[np.array(r.per_frame["success"])] for r in res])
            row = dict(sigma=sigma, order=order, config=name, success=100 * np.mean([r.success_5 for r in res]),
                       per_object={r.object: 100 * r.success_5 for r in res},
                       conf_median=float(np.median(conf)), conf_p5=float(np.percentile(conf, 5)),
                       false_lost=100 * float(np.mean(lost)),
                       ms=float(np.median(np.concatenate([r.per_frame["ms"] for r in res]))))
            rows.append(row)
            print(row, flush=True)
    objects = sorted(rows[0]["per_object"])
    md = ["| noise sigma | order | tracker | success (%) | " + " | ".join(objects) +
          " | confidence at correct poses, median / p5 | correct frames flagged lost (%) | median ms |",
          "|---" * (7 + len(objects)) + "|"]
    for r in rows:
        md.append(f"| {r['sigma']:g} | {r['order'] if r['sigma'] else '-'} | {r['config']} | {r['success']:.1f} | "
                  + " | ".join(f"{r['per_object'][o]:.1f}" for o in objects)
                  + f" | {r['conf_median']:.2f} / {r['conf_p5']:.2f} | {r['false_lost']:.1f} | {r['ms']:.2f} |")
    (out / "noise.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for name in CONFIGS:
        for order, ls in (("noise_then_blur", "-"), ("blur_then_noise", "--")):
            sel = [r for r in rows if r["config"] == name and (r["order"] == order or r["sigma"] == 0)]
            sel.sort(key=lambda r: r["sigma"])
            xs = [r["sigma"] for r in sel]
            axes[0].plot(xs, [r["success"] for r in sel], ls, marker="o", label=f"{name}, {order.replace('_', ' ')}")
            axes[1].plot(xs, [r["conf_median"] for r in sel], ls, marker="o")
    axes[0].set_xlabel("noise sigma (grey levels)")
    axes[0].set_ylabel("success 5 cm / 5 deg (%)")
    axes[1].set_xlabel("noise sigma (grey levels)")
    axes[1].set_ylabel("median confidence at correct poses")
    axes[1].axhline(0.5, color="k", lw=0.8, ls=":")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "noise.png", dpi=110)


if __name__ == "__main__":
    main()
