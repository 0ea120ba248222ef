"""Scaling of rbot's tracking time with image size, number of bodies and points per view, and of
template precomputation with mesh size; writes docs/scaling.png and a markdown table.

Usage: .venv/bin/python scripts/bench_scaling.py [--frames 60] [--out table.md]
Frames are rendered here (pyrender/OSMesa); tracking starts from the ground truth and follows an
RBOT-style trajectory; times are per frame of the tracking cycle, median after 10 warm-up frames.
"""
from __future__ import annotations

import argparse
import os
import platform
import threading
import time
from pathlib import Path

import numpy as np
import trimesh

from rbot import RBOT_INTRINSICS, Body, Intrinsics, MultiTracker, TemplateConfig, Tracker, generate_templates
from rbot.bench.metrics import rbot_success
from rbot.bench.render import Renderer
from rbot.bench.sequence import MovingBackground, random_trajectory

ROOT = Path(__file__).resolve().parent.parent
WARM = 10


def camera(width, height):
    s = width / 640.0
    return Intrinsics(RBOT_INTRINSICS.fx * s, RBOT_INTRINSICS.fy * s, (width - 1) / 2, (height - 1) / 2, width, height)


def render_frames(cam, bodies, trajs, n):
    r = Renderer(cam, bodies)
    bg = MovingBackground(cam, n, seed=3)
    return [r.render([t[i] for t in trajs], background=bg.frame(i), masks=False).rgb for i in range(n)]


def time_single(templates, cam, frames, traj):
    tr = Tracker(templates, cam)
    tr.reset(frames[0], traj[0])
    T, ms, ok = traj[0], [], []
    for i in range(1, len(frames)):
        t0 = time.perf_counter()
        T = tr.track(frames[i], T).T_camera_body
        ms.append(1000 * (time.perf_counter() - t0))
        ok.append(rbot_success(T, traj[i]))
        if not ok[-1]:
            T = traj[i]
            tr.reset(frames[i], T)
    return float(np.median(ms[WARM:])), float(np.mean(ok))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    n = args.frames
    names = ["drill", "mug", "house", "lbracket"]
    bodies = [Body.from_file(ROOT / "meshes" / f"{k}.obj", 1.0) for k in names]
    tpl = {k: generate_templates(b, TemplateConfig(n_divides=3, n_points=400)) for k, b in zip(names, bodies)}
    lines = [f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
             f"date {time.strftime('%Y-%m-%d')}. Command: `.venv/bin/python scripts/bench_scaling.py --frames {n}`.",
             "Templates at n_divides=3 (the per-frame work does not depend on the number of views).", ""]
    results = {}

    # image size
    rows = []
    for w, h in ((640, 512), (1280, 1024), (1920, 1080)):
        cam = camera(w, h)
        traj = random_trajectory(n, seed=11, diameter=bodies[0].diameter, intrinsics=cam)
        frames = render_frames(cam, [bodies[0]], [traj], n)
        ms, s = time_single(tpl["drill"], cam, frames, traj)
        rows.append((f"{w}x{h}", ms, s))
        print("size", rows[-1], flush=True)
    results["image size"] = rows

    # points per view (n_lines)
    cam = camera(640, 512)
    traj = random_trajectory(n, seed=11, diameter=bodies[0].diameter, intrinsics=cam)
    frames = render_frames(cam, [bodies[0]], [traj], n)
    rows = []
    from rbot import TrackerConfig

    for n_lines in (100, 200, 400):
        tr = Tracker(tpl["drill"], cam, TrackerConfig.srt3d({"lines.n_lines": n_lines}))
        tr.reset(frames[0], traj[0])
        T, ms = traj[0], []
        for i in range(1, n):
            t0 = time.perf_counter()
            T = tr.track(frames[i], T).T_camera_body
            ms.append(1000 * (time.perf_counter() - t0))
            if not rbot_success(T, traj[i]):
                T = traj[i]
                tr.reset(frames[i], T)
        rows.append((n_lines, float(np.median(ms[WARM:]))))
        print("lines", rows[-1], flush=True)
    results["points per view"] = rows

    # number of bodies: side by side, each on its own RBOT-style trajectory shifted sideways
    rows = []
    for k in (1, 2, 4):
        trajs = []
        for j in range(k):
            t = random_trajectory(n, seed=20 + j, diameter=0.6, intrinsics=cam, border_fraction=0.0)
            t[:, 0, 3] += (j - (k - 1) / 2) * 0.12
            trajs.append(t)
        frames = render_frames(cam, bodies[:k], trajs, n)
        mt = MultiTracker(bodies[:k], [tpl[x] for x in names[:k]], cam)
        mt.reset(frames[0], [t[0] for t in trajs])
        P, ms = [t[0] for t in trajs], []
        for i in range(1, n):
            t0 = time.perf_counter()
            P = [r.T_camera_body for r in mt.track(frames[i], P)]
            ms.append(1000 * (time.perf_counter() - t0))
            for j in range(k):
                if not rbot_success(P[j], trajs[j][i]):
                    P[j] = trajs[j][i]
                    mt.reset(frames[i], P, which=j)
        # the same bodies as independent single-body trackers, sequential and in threads
        trs = [Tracker(tpl[x], cam) for x in names[:k]]
        for tr, t in zip(trs, trajs):
            tr.reset(frames[0], t[0])
        seq, par = [], []
        for i in range(1, n):
            t0 = time.perf_counter()
            for tr, t in zip(trs, trajs):
                tr.track(frames[i], t[i - 1])
            seq.append(1000 * (time.perf_counter() - t0))
            t0 = time.perf_counter()
            th = [threading.Thread(target=tr.track, args=(frames[i], t[i - 1])) for tr, t in zip(trs, trajs)]
            for x in th:
                x.start()
            for x in th:
                x.join()
            par.append(1000 * (time.perf_counter() - t0))
        rows.append((k, float(np.median(ms[WARM:])), float(np.median(seq[WARM:])), float(np.median(par[WARM:]))))
        print("bodies", rows[-1], flush=True)
    results["bodies"] = rows

    # precompute time against mesh size
    rows = []
    for sub in (3, 4, 5, 6):
        m = trimesh.creation.icosphere(sub, 1.0)
        v = m.vertices * [0.05, 0.08, 0.11]
        v += 0.006 * np.sin(7 * m.vertices[:, [1]]) * m.vertices  # bumps: not a quadric
        body = Body.from_trimesh(trimesh.Trimesh(v, m.faces), 1.0, name=f"blob{sub}")
        t0 = time.perf_counter()
        generate_templates(body, TemplateConfig())
        rows.append((len(m.faces), time.perf_counter() - t0))
        print("precompute", rows[-1], flush=True)
    results["precompute"] = rows

    lines += ["| image size | median ms/frame | success |", "|---|---|---|"]
    lines += [f"| {a} | {b:.2f} | {100 * c:.0f} % |" for a, b, c in results["image size"]]
    lines += ["", "| lines per frame (lines.n_lines) | median ms/frame |", "|---|---|"]
    lines += [f"| {a} | {b:.2f} |" for a, b in results["points per view"]]
    lines += ["", "| bodies | MultiTracker (occlusion) ms | independent trackers, sequential ms | "
              "independent trackers, one thread each ms |", "|---|---|---|---|"]
    lines += [f"| {a} | {b:.2f} | {c:.2f} | {d:.2f} |" for a, b, c, d in results["bodies"]]
    lines += ["", "| mesh faces | precompute 2562 views x 200 points (s) |", "|---|---|"]
    lines += [f"| {a} | {b:.1f} |" for a, b in results["precompute"]]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 4, figsize=(14, 3.2))
    r = results["image size"]
    ax[0].plot([x[0] for x in r], [x[1] for x in r], "o-")
    ax[0].set_title("ms/frame vs image size")
    ax[0].set_ylim(bottom=0)
    r = results["bodies"]
    ax[1].plot([x[0] for x in r], [x[1] for x in r], "o-", label="MultiTracker")
    ax[1].plot([x[0] for x in r], [x[2] for x in r], "s--", label="sequential")
    ax[1].plot([x[0] for x in r], [x[3] for x in r], "^:", label="threads")
    ax[1].set_title("ms/frame vs bodies")
    ax[1].legend(fontsize=7)
    ax[1].set_ylim(bottom=0)
    r = results["points per view"]
    ax[2].plot([x[0] for x in r], [x[1] for x in r], "o-")
    ax[2].set_title("ms/frame vs lines per body")
    ax[2].set_ylim(bottom=0)
    r = results["precompute"]
    ax[3].semilogx([x[0] for x in r], [x[1] for x in r], "o-")
    ax[3].set_title("precompute s vs mesh faces")
    ax[3].set_ylim(bottom=0)
    fig.tight_layout()
    fig.savefig(ROOT / "docs" / "scaling.png", dpi=110)


if __name__ == "__main__":
    main()
