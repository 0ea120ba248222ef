"""Peak resident memory of tracking one body (templates loaded, 300 frames of a sequence) and of
the bare interpreter with rbot imported, each in a fresh process.

Usage: .venv/bin/python scripts/bench_memory.py ROOT [--object drill]
"""
import argparse
import json
import subprocess
import sys

CHILD = r"""
import json, resource, sys
mode, root, obj = sys.argv[1], sys.argv[2], sys.argv[3]
import rbot
if mode == "track":
    from rbot.cli import make_tracker_factory
    from rbot.bench.dataset import RbotDataset
    ds = RbotDataset(root)
    tr = make_tracker_factory("srt3d")(ds, obj, "a_regular")
    T = ds.poses_first[0]
    tr.reset(ds.frame(obj, "a_regular", 0), T)
    for i in range(1, 301):
        T = tr.track(ds.frame(obj, "a_regular", i), T).T_camera_body
print(json.dumps({"peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--object", default="drill")
    a = ap.parse_args()
    for mode in ("import", "track"):
        out = subprocess.run([sys.executable, "-c", CHILD, mode, a.root, a.object], check=True, capture_output=True,
                             text=True).stdout
        print(mode, json.loads(out.strip().splitlines()[-1]))


if __name__ == "__main__":
    main()
