"""Re-detection after the body leaves the image: is it found again, and how fast?

Each scene: a bundled body over a moving photograph, visible and slowly moving for 10 frames, gone
(out of the image) for --absent frames, then back for 20 frames at a place up to 10 cm across the
image from where it left, +-10 % in depth, turned by 0, 15, 30 or 45 deg about a random axis, and
moving slowly again. The tracker runs without resets from the true pose of frame 0 (the caller
passes back the pose the tracker returned, as a user would). Reported per configuration: scenes in
which the body is found again (a frame within 5 cm / 5 deg after it reappears), found within 10
frames of reappearing (the mug by the rotation of its axis), absent frames the tracker reports as not lost
(taken for the body), and
the time of lost frames.

Usage: .venv/bin/python scripts/bench_redetection.py [--configs defaults plain] [--absent 30]
       [--turns 0 15 30 45] [--seed 0]
"""
from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np

from rbot import RBOT_INTRINSICS, Body, TemplateConfig, Tracker, TrackerConfig
from rbot.bench.metrics import pose_errors, symmetric_pose_errors
from rbot.bench.render import Renderer
from rbot.bench.sequence import MovingBackground
from rbot.config import TRACK_DEFAULTS
from rbot.geometry import exp_so3
from rbot.template_cache import cached_templates

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = {"defaults": dict(TRACK_DEFAULTS), "plain": {}}
VISIBLE, BACK = 10, 20
# judged by the rotation of its axis (a body of revolution): the z line through its cylinder's centre
SYMMETRY = {"mug": ((0.0, 0.0, 1.0), (-0.02465, 0.0, 0.0))}


def scene(rng, turn_deg: float, absent: int):
    """Poses (None while absent) of one scene: 10 visible, `absent` gone, 20 back."""
    R0 = exp_so3(rng.normal(0, 1.2, 3))
    t0 = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04), rng.uniform(0.5, 0.7)])
    w = rng.normal(0, 0.01, 3)  # slow motion: ~0.6 deg and a few mm per frame
    v = rng.normal(0, 0.002, 3)
    poses = []
    for i in range(VISIBLE):
        T = np.eye(4)
        T[:3, :3] = exp_so3(w * i) @ R0
        T[:3, 3] = t0 + v * i
        poses.append(T)
    poses += [None] * absent
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    last = poses[VISIBLE - 1]
    shift = rng.normal(size=2)
    shift *= rng.uniform(0.0, 0.10) / np.linalg.norm(shift)
    R1 = exp_so3(axis * np.radians(turn_deg)) @ last[:3, :3]
    t1 = last[:3, 3] + np.array([shift[0], shift[1], 0.0])
    t1[2] *= rng.uniform(0.9, 1.1)
    t1[:2] = np.clip(t1[:2], -0.06 * t1[2], 0.06 * t1[2])  # inside the view
    for i in range(BACK):
        T = np.eye(4)
        T[:3, :3] = exp_so3(w * i) @ R1
        T[:3, 3] = t1 + v * i
        poses.append(T)
    return poses


def run(tracker, frames, poses, axis=None):
    """(found again, frames from reappearing to the first good frame or None, absent frames not
    flagged lost, ms of lost frames)."""
    tracker.reset(frames[0], poses[0])
    T = poses[0]
    back_at = VISIBLE + sum(p is None for p in poses)
    first_good, taken, lost_ms = None, 0, []
    for i in range(1, len(frames)):
        t0 = time.perf_counter()
        r = tracker.track(frames[i], T)
        dt = 1000 * (time.perf_counter() - t0)
        T = r.T_camera_body
        if r.lost:
            lost_ms.append(dt)
        if poses[i] is None:
            taken += not r.lost
        elif i >= back_at and first_good is None:
            e_t, e_r = pose_errors(T, poses[i]) if axis is None else symmetric_pose_errors(T, poses[i], *axis)
            if e_t <= 0.05 and e_r <= 5.0 and not r.lost:
                first_good = i - back_at
    return first_good is not None, first_good, taken, lost_ms


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--configs", nargs="+", default=["defaults", "plain"], choices=sorted(CONFIGS))
    ap.add_argument("--absent", type=int, default=30)
    ap.add_argument("--turns", nargs="+", type=float, default=[0.0, 15.0, 30.0, 45.0])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cam = RBOT_INTRINSICS
    names = ["drill", "house", "lbracket", "mug"]
    bodies = {n: Body.from_file(ROOT / "meshes" / f"{n}.obj", 1.0, name=n) for n in names}
    templates = {n: cached_templates(b, TemplateConfig()) for n, b in bodies.items()}
    rng = np.random.default_rng(args.seed)
    scenes = []
    for n in names:
        renderer = Renderer(cam, [bodies[n]])
        for turn in args.turns:
            poses = scene(rng, turn, args.absent)
            bg = MovingBackground(cam, len(poses), seed=args.seed * 100 + len(scenes))
            frames = [renderer.render([T], background=bg.frame(i), masks=False).rgb for i, T in enumerate(poses)]
            scenes.append((n, turn, frames, poses))
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, date "
          f"{time.strftime('%Y-%m-%d %H:%M')}. Command: `.venv/bin/python scripts/bench_redetection.py --configs "
          f"{' '.join(args.configs)} --absent {args.absent} --turns {' '.join(f'{t:g}' for t in args.turns)} "
          f"--seed {args.seed}`; {len(scenes)} scenes ({len(names)} bodies x {len(args.turns)} turns)")
    print("| configuration | found again | within 10 frames of reappearing | frames to find (median / max) | "
          "absent frames taken for the body | lost frames median / p95 ms |\n|---|---|---|---|---|---|")
    for c in args.configs:
        found, quick, delays, taken, lost_ms, per = 0, 0, [], 0, [], []
        for n, turn, frames, poses in scenes:
            tracker = Tracker(templates[n], cam, TrackerConfig.srt3d(CONFIGS[c]))
            f, d, tk, ms = run(tracker, frames, poses, SYMMETRY.get(n))
            found += f
            quick += f and d <= 10
            delays += [d] if f else []
            taken += tk
            lost_ms += ms
            per.append(f"{n} {turn:g} deg: {'-' if d is None else d}")
        n_absent = len(scenes) * args.absent
        spread = f"{np.median(delays):.0f} / {max(delays)}" if delays else "-"
        ms = f"{np.median(lost_ms):.1f} / {np.percentile(lost_ms, 95):.1f}" if lost_ms else "-"
        print(f"| {c} | {found} / {len(scenes)} | {quick} | {spread} | {taken} of {n_absent} | {ms} |")
        print(f"<!-- {c}: frames to find per scene: {'; '.join(per)} -->")


if __name__ == "__main__":
    main()
