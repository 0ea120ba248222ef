"""Where the time of one tracking cycle goes, per backend: cProfile of 300 frames on a rendered
frame of the drill, grouped into compiled kernels, numpy work and Python glue.

Usage: .venv/bin/python scripts/profile_track.py [--backend numba|numpy] [--top 12]
"""
from __future__ import annotations

import argparse
import cProfile
import pstats
import time
from pathlib import Path

import numpy as np

from rbot import RBOT_INTRINSICS, Body, TemplateConfig, Tracker, generate_templates
from rbot.bench.render import Renderer
from rbot.bench.sequence import MovingBackground
from rbot.geometry import exp_so3

ROOT = Path(__file__).resolve().parent.parent


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--backend", default="numba")
    ap.add_argument("--top", type=int, default=12)
    args = ap.parse_args()
    cam = RBOT_INTRINSICS
    body = Body.from_file(ROOT / "meshes" / "drill.obj", 1.0)
    t = generate_templates(body, TemplateConfig(n_divides=3))
    T = np.eye(4)
    T[:3, :3] = exp_so3([0.4, 2.2, 0.3])
    T[:3, 3] = [0.03, -0.02, 0.6]
    img = Renderer(cam, [body]).render([T], background=MovingBackground(cam, 2, seed=0).frame(0), masks=False).rgb
    tr = Tracker(t, cam, backend=args.backend)
    tr.reset(img, T)
    for _ in range(30):
        tr.track(img, T)
    ms = []
    for _ in range(300):
        t0 = time.perf_counter()
        tr.track(img, T)
        ms.append(1000 * (time.perf_counter() - t0))
    print(f"backend {args.backend}: median {np.median(ms):.3f} ms, p95 {np.percentile(ms, 95):.3f} ms per frame")
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(300):
        tr.track(img, T)
    prof.disable()
    st = pstats.Stats(prof)
    total = sum(v[2] for v in st.stats.values())
    groups = {"compiled kernels": 0.0, "numpy / builtins": 0.0, "rbot Python glue": 0.0}
    for (fn, _, _name), v in st.stats.items():
        tt = v[2]
        if "_kernels.py" in fn:
            groups["compiled kernels"] += tt
        elif "/rbot/" in fn:
            groups["rbot Python glue"] += tt
        else:
            groups["numpy / builtins"] += tt
    print("| part | share of profiled time |\n|---|---|")
    for k, v in groups.items():
        print(f"| {k} | {100 * v / total:.0f} % |")
    print(f"\ntop {args.top} functions by own time (ms per frame):\n| function | ms/frame |\n|---|---|")
    rows = sorted(st.stats.items(), key=lambda kv: -kv[1][2])[: args.top]
    for (fn, _line, name), v in rows:
        print(f"| {Path(fn).name}:{name} | {1000 * v[2] / 300:.3f} |")


if __name__ == "__main__":
    main()
