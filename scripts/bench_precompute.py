"""Benchmark template precomputation: wall time and peak RSS per mesh (2562 views x 200 points).

Each mesh runs in a fresh subprocess so that peak memory is its own.
Usage: .venv/bin/python scripts/bench_precompute.py [--out docs/bench_precompute.md]
"""
from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared" / "data" / "meshes"

CHILD = r"""
import json, resource, sys, time, numpy as np
from rbot import Body, TemplateConfig, generate_templates
path, unit, tz = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
T = np.eye(4); T[2, 3] = tz
body = Body.from_file(path, unit, T_body_mesh=T)
t0 = time.perf_counter()
t = generate_templates(body, TemplateConfig())
dt = time.perf_counter() - t0
print(json.dumps({"faces": len(body.faces), "seconds": dt, "views": t.n_views, "points": t.n_points,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    meshes = [(SHARED / "schauma.obj", 1.0, -0.097)] if (SHARED / "schauma.obj").exists() else []
    meshes += [(p, 1.0, 0.0) for p in sorted((ROOT / "meshes").glob("*.obj"))]
    rows = []
    for path, unit, tz in meshes:
        out = subprocess.run([sys.executable, "-c", CHILD, str(path), str(unit), str(tz)], check=True,
                             capture_output=True, text=True).stdout
        r = json.loads(out.strip().splitlines()[-1])
        r["mesh"] = path.name
        rows.append(r)
        print(f"{path.name}: {r['faces']} faces, {r['seconds']:.1f} s, peak RSS {r['peak_rss_mb']:.0f} MB", flush=True)
    lines = [f"Machine: {platform.processor() or platform.machine()}, {__import__('os').cpu_count()} cores, "
             f"Python {platform.python_version()}; date {time.strftime('%Y-%m-%d')}.",
             "Command: `.venv/bin/python scripts/bench_precompute.py`", "",
             "| mesh | faces | views x points | seconds | peak RSS (MB) |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['mesh']} | {r['faces']} | {r['views']} x {r['points']} | {r['seconds']:.1f} | "
                     f"{r['peak_rss_mb']:.0f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
