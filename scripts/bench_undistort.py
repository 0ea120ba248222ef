"""Cost of undistorting a frame (precomputed map + cv2.remap) per frame, beside the tracking call.

Usage: .venv/bin/python scripts/bench_undistort.py
Prints a markdown table for docs/benchmarks.md: median / p95 ms of the remap alone, at RBOT's
640x512 and at 1280x720 and 1920x1080, and of Tracker.track on the same frame with and without
distortion in the intrinsics (one thread).
"""
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import cv2  # noqa: E402

from rbot import RBOT_INTRINSICS, Body, Intrinsics, TemplateConfig, Tracker  # noqa: E402
from rbot.geometry import exp_so3  # noqa: E402
from rbot.template_cache import cached_templates  # noqa: E402
from rbot.undistort import Undistorter  # noqa: E402

cv2.setNumThreads(1)
DIST = (-0.25, 0.08, 0.001, -0.0005, 0.0)
REPEATS = 300


def stats(fn):
    fn()
    ts = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1000)
    return np.median(ts), np.percentile(ts, 95)


def main():
    rng = np.random.default_rng(0)
    print(f"machine: {platform.processor() or platform.machine()}, {time.strftime('%Y-%m-%d')}, cv2 threads 1")
    print("| frame | undistort median / p95 (ms) |")
    print("|---|---|")
    for w, h in ((640, 512), (1280, 720), (1920, 1080)):
        cam = Intrinsics(0.9 * w, 0.9 * w, w / 2 - 0.5, h / 2 - 0.5, w, h, DIST)
        u = Undistorter(cam)
        frame = rng.integers(0, 256, (h, w, 3), np.uint8)
        med, p95 = stats(lambda u=u, frame=frame: u(frame))
        print(f"| {w}x{h} | {med:.2f} / {p95:.2f} |")
    from conftest import MESHES, render_over_photo

    body = Body.from_file(MESHES / "drill.obj", 1.0)
    t = cached_templates(body, TemplateConfig())
    T = np.eye(4)
    T[:3, :3] = exp_so3(np.array([0.4, 2.2, 0.3]))
    T[:3, 3] = [0.03, -0.02, 0.6]
    frame = render_over_photo([body], [T])
    cam = Intrinsics(*[getattr(RBOT_INTRINSICS, k) for k in ("fx", "fy", "cx", "cy", "width", "height")], DIST)
    print("\n| Tracker.track, drill, 640x512 | median / p95 (ms) |")
    print("|---|---|")
    for name, c in (("pinhole intrinsics", RBOT_INTRINSICS), ("with distortion (undistorts each frame)", cam)):
        tr = Tracker(t, c)
        tr.reset(frame, T)
        med, p95 = stats(lambda tr=tr: tr.track(frame, T))
        print(f"| {name} | {med:.2f} / {p95:.2f} |")


if __name__ == "__main__":
    main()
