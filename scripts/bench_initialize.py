"""Starting from a box: Tracker.initialize on rendered RBOT-style sequences.

For every object x variant x start frame: the projected bounding box of the object at its true
pose, grown by 10 % about its centre and clipped to the image (what a 2-D detector returns), given
to Tracker.initialize with the `rbot track` defaults and no pose; success = within 5 cm / 5 deg
(the RBOT rule; for objects given with --symmetry also the symmetry-aware rotation error). And, for
"not found": a box of the same size mirrored to the other side of the image, where it does not
overlap the body's. Writes one markdown table to stdout.

Usage: .venv/bin/python scripts/bench_initialize.py ROOT [--starts 0 60 120 180]
       [--variants a_regular b_dynamiclight c_noisy d_occlusion] [--symmetry mug=z ...] [--objects drill ...]
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from rbot.bench.dataset import RbotDataset
from rbot.bench.metrics import pose_errors, symmetric_pose_errors
from rbot.cli import make_tracker_factory
from rbot.cli.evaluate import parse_symmetry
from rbot.config import TRACK_DEFAULTS


def true_box(vertices, T, cam, grow=1.1):
    """Projected bounding box (x, y, w, h px) of the vertices at pose T, grown about its centre,
    clipped to the image."""
    X = vertices @ T[:3, :3].T + T[:3, 3]
    u = cam.fx * X[:, 0] / X[:, 2] + cam.cx
    v = cam.fy * X[:, 1] / X[:, 2] + cam.cy
    cu, cv = 0.5 * (u.min() + u.max()), 0.5 * (v.min() + v.max())
    w, h = grow * (u.max() - u.min()), grow * (v.max() - v.min())
    x0, y0 = max(cu - w / 2, 0.0), max(cv - h / 2, 0.0)
    x1, y1 = min(cu + w / 2, cam.width - 1.0), min(cv + h / 2, cam.height - 1.0)
    return (x0, y0, x1 - x0, y1 - y0)


def mirrored_box(box, cam):
    """The box mirrored through the image centre, or None where it overlaps the original."""
    x, y, w, h = box
    m = (cam.width - 1.0 - x - w, cam.height - 1.0 - y - h, w, h)
    overlap = not (m[0] > x + w or x > m[0] + w or m[1] > y + h or y > m[1] + h)
    return None if overlap else m


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--starts", type=int, nargs="+", default=[0, 60, 120, 180])
    ap.add_argument("--variants", nargs="+", default=["a_regular", "b_dynamiclight", "c_noisy", "d_occlusion"])
    ap.add_argument("--symmetry", action="append", default=[], metavar="OBJECT=AXIS[@X,Y,Z][:N]")
    ap.add_argument("--objects", nargs="+", default=None, help="only these objects (default: all)")
    args = ap.parse_args()
    ds = RbotDataset(args.root)
    symmetry = parse_symmetry(args.symmetry)
    factory = make_tracker_factory("srt3d", **TRACK_DEFAULTS)
    rows = []
    for obj in args.objects or ds.objects:
        body, _ = factory.templates_of(ds, ds.mesh_path(obj), obj)
        axis = symmetry.get(obj)
        ok = ok_sym = among = ambiguous = empty_taken = empty_tried = 0
        n_alternatives, seconds, n = [], [], 0
        for variant in args.variants:
            cam = ds.camera_of(obj, variant)
            poses = ds.poses_of(obj, variant)
            for k in args.starts:
                frame = ds.frame(obj, variant, k)
                tracker = factory(ds, obj, variant)
                box = true_box(body.vertices, poses[k], cam)
                t0 = time.perf_counter()
                res = tracker.initialize(frame, box)
                seconds.append(time.perf_counter() - t0)
                n += 1
                if res.found:
                    e_t, e_r = pose_errors(res.T_camera_body, poses[k])
                    ok += e_t <= 0.05 and e_r <= 5.0
                    if axis is not None:
                        e_t, e_r = symmetric_pose_errors(res.T_camera_body, poses[k], *axis)
                    ok_sym += e_t <= 0.05 and e_r <= 5.0
                    among += any(pose_errors(P, poses[k])[0] <= 0.05 and pose_errors(P, poses[k])[1] <= 5.0
                                 for P in [res.T_camera_body] + [c.T_camera_body for c in res.alternatives])
                ambiguous += res.ambiguous
                n_alternatives.append(len(res.alternatives))
                empty = mirrored_box(box, cam)
                if empty is not None:
                    empty_tried += 1
                    empty_taken += factory(ds, obj, variant).initialize(frame, empty).found
        rows.append((obj, ok, ok_sym, among, n, ambiguous, max(n_alternatives), empty_taken, empty_tried,
                     np.median(seconds), max(seconds), axis is not None))
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, date "
          f"{time.strftime('%Y-%m-%d %H:%M')}. Command: `.venv/bin/python scripts/bench_initialize.py {args.root}"
          f"{''.join(' --symmetry ' + s for s in args.symmetry)}`; starts at frames {args.starts} of {args.variants}")
    print("| object | within 5 cm / 5 deg | symmetry-aware | the truth among the pose and its alternatives | "
          "flagged ambiguous (most alternatives) | empty boxes taken for the body | time median / max (s) |\n"
          "|---|---|---|---|---|---|---|")
    tot_ok = tot_n = 0
    for obj, ok, ok_sym, am, n, amb, alt, et, etr, med, mx, sym in rows:
        print(f"| {obj}{' (symmetric)' if sym else ''} | {ok} / {n} | {ok_sym if sym else ok} / {n} | {am} / {n} | "
              f"{amb} ({alt}) | "
              f"{et} / {etr} | {med:.2f} / {mx:.2f} |")
        if not sym:
            tot_ok, tot_n = tot_ok + ok, tot_n + n
    share = 100 * tot_ok / max(tot_n, 1)
    print(f"\nNon-symmetric objects: {tot_ok} of {tot_n} starts within 5 cm / 5 deg ({share:.1f} %).")


if __name__ == "__main__":
    main()
