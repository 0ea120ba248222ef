"""OpenCV's contour trackers (cv2.rapid: RAPID, OLS, GOS) under the RBOT protocol on the same
sequences as rbot. Run in the peers' environment (bash scripts/setup_peers.sh):

    .venv-peers/bin/python scripts/bench_peers.py ROOT [--frames 300] [--variants a_regular ...]
        [--out docs/results/peers.json]

Each tracker gets the previous pose, refines it on the frame (one call: more iterations drift further,
measured), and is reset to
the ground truth on failure, exactly as rbot is (rbot.bench.protocol.run_sequence).
"""
from __future__ import annotations

import argparse
import json
import time

import cv2
import numpy as np
import trimesh

from rbot.bench.dataset import VARIANTS, RbotDataset
from rbot.bench.protocol import run_sequence


class RapidPeer:
    def __init__(self, kind: str, vertices: np.ndarray, faces: np.ndarray, K: np.ndarray, iterations: int = 1):
        self.kind = kind
        self.pts = np.ascontiguousarray(vertices, dtype=np.float32)
        self.tris = np.ascontiguousarray(faces, dtype=np.int32)
        self.K = K.astype(np.float64)
        self.iterations = iterations
        self.num, self.len = 100, 20
        self.term = (cv2.TERM_CRITERIA_MAX_ITER | cv2.TERM_CRITERIA_EPS, iterations, 1.5)
        self._make()

    def _make(self):
        if self.kind == "ols":
            self.t = cv2.rapid.OLSTracker_create(self.pts, self.tris)
        elif self.kind == "gos":
            self.t = cv2.rapid.GOSTracker_create(self.pts, self.tris)
        else:
            self.t = None

    def reset(self, frame=None, T_camera_body=None):
        if self.t is not None:
            self.t.clearState()

    def track(self, frame, T):
        img = np.ascontiguousarray(frame[..., ::-1])
        rvec = cv2.Rodrigues(T[:3, :3])[0]
        tvec = T[:3, 3].reshape(3, 1).copy()
        try:
            if self.t is None:
                for _ in range(self.iterations):
                    out = cv2.rapid.rapid(img, self.num, self.len, self.pts, self.tris, self.K, rvec, tvec)
                    rvec, tvec = out[1], out[2]
            else:
                out = self.t.compute(img, self.num, self.len, self.K, rvec, tvec, self.term)
                rvec, tvec = out[1], out[2]
        except cv2.error:
            return T  # the peer gave up on this frame: keep the pose (counted by the protocol)
        R = cv2.Rodrigues(rvec)[0]
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(tvec))):
            return T
        P = np.eye(4)
        P[:3, :3] = R
        P[:3, 3] = tvec.reshape(3)
        return P


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("root")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--objects", nargs="+", default=None)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS))
    ap.add_argument("--peers", nargs="+", default=["rapid", "ols", "gos"])
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    ds = RbotDataset(args.root)
    K = ds.camera.K
    rows = []
    for obj in args.objects or ds.objects:
        mesh = trimesh.load(ds.mesh_path(obj), force="mesh", process=True)
        verts = np.asarray(mesh.vertices) * 0.001  # dataset meshes are in millimetres
        for peer in args.peers:
            for v in args.variants:
                t0 = time.perf_counter()
                r = run_sequence(RapidPeer(peer, verts, np.asarray(mesh.faces), K), ds, obj, v, max_frames=args.frames)
                rows.append({"peer": peer, "object": obj, "variant": v, "success_5": r.success_5,
                             "ms_median": r.ms_median, "ms_p95": r.ms_p95, "n_frames": r.n_frames})
                print(rows[-1], f"{time.perf_counter() - t0:.0f} s", flush=True)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump({"cv2": cv2.__version__, "rows": rows}, fh, indent=1)


if __name__ == "__main__":
    main()
