"""Several bodies in the same frames, with occlusion between them.

Each body has its own Tracker (colour model, motion model); in every correspondence iteration a
line of one body is dropped when its centre, or a point occlusion_dilation_px away, is covered by
another body nearer the camera, found by ray casting the other bodies' meshes at their current
poses (embree; no rendering).
"""
from __future__ import annotations

import numpy as np

from .camera import Intrinsics
from .config import TrackerConfig
from .errors import InputError
from .geometry import check_pose
from .tracker import Tracker, TrackResult


class MultiTracker:
    """Tracks several bodies in the same frames. Each body keeps its own colour model; a line of
    one body is dropped when its centre (or a point occlusion_dilation_px away, 5-point cross) is
    covered by another body nearer the camera, found by ray casting the other bodies' meshes at
    their current poses (embree; no rendering). Motion prediction works per body; the recovery
    search is single-body only (Tracker)."""

    def __init__(self, bodies, templates, intrinsics: Intrinsics, config: TrackerConfig = TrackerConfig()):
        if len(bodies) != len(templates) or not bodies:
            raise InputError(f"MultiTracker needs one templates object per body, got {len(bodies)} bodies and "
                             f"{len(templates)} templates")
        configs = list(config) if isinstance(config, (list, tuple)) else [config] * len(bodies)
        if len(configs) != len(bodies):
            raise InputError(f"MultiTracker got {len(configs)} configs for {len(bodies)} bodies: pass one "
                             "TrackerConfig for all, or a list with one per body")
        self.bodies = list(bodies)
        self.trackers = [Tracker(t, intrinsics, c) for t, c in zip(templates, configs)]
        for b, t in zip(self.bodies, templates):
            if b.mesh_hash != t.mesh_hash:
                raise InputError(f"templates of {t.body_name!r} were made for another mesh than body {b.name!r}")
        self.intrinsics = intrinsics
        self._poses = [None] * len(bodies)
        meshes = [b.merged_mesh() for b in self.bodies]
        self._rays = [m.ray for m in meshes]
        # plane of every triangle (unit normal, offset) for hit distances from intersects_first
        self._planes = [(np.asarray(m.face_normals), np.einsum("ij,ij->i", m.face_normals, m.vertices[m.faces[:, 0]]))
                        for m in meshes]

    @property
    def n_bodies(self) -> int:
        return len(self.trackers)

    def reset(self, frame=None, poses=None, which=None):
        """Reset every body's colour model (or only body `which`), re-initialising from frame and poses."""
        if which is None:
            idx = list(range(self.n_bodies))
        elif isinstance(which, (int, np.integer)) and not isinstance(which, bool) and 0 <= which < self.n_bodies:
            idx = [int(which)]
        else:
            raise InputError(f"which must be a body index in 0..{self.n_bodies - 1} or None, got {which!r}")
        if poses is not None and (not isinstance(poses, (list, tuple)) or len(poses) != self.n_bodies):
            raise InputError(f"reset needs a list of {self.n_bodies} poses (one per body, in the order of the "
                             f"bodies), got {type(poses).__name__} of length {len(poses) if hasattr(poses, '__len__') else '?'}")
        if frame is not None:
            frame = self.trackers[0].prepare_frame(frame)
            if poses is None:
                raise InputError("reset(frame, poses) needs the poses together with the frame")
            for k in idx:
                check_pose(poses[k], f"poses[{k}]")  # all validated before any colour model is forgotten
        for k in idx:
            self.trackers[k].reset(frame, None if poses is None else poses[k], _prepared=True)

    def _occlusion_for(self, b):
        cam = self.intrinsics
        r = self.trackers[b].config.occlusion_dilation_px
        offsets = np.array([[0.0, 0.0], [r, 0.0], [-r, 0.0], [0.0, r], [0.0, -r]])

        tracker = self.trackers[b]

        def keep(center, Xc):
            t0 = tracker.timers.tic()
            m = len(center)
            uv = (center[:, None, :] + offsets[None]).reshape(-1, 2)
            d = np.column_stack([(uv[:, 0] - cam.cx) / cam.fx, (uv[:, 1] - cam.cy) / cam.fy, np.ones(len(uv))])
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            own = np.repeat(np.linalg.norm(Xc, axis=1), len(offsets))
            covered = np.zeros(len(uv), dtype=bool)
            for o, T in enumerate(self._poses):
                if o == b or T is None:
                    continue
                R, t = T[:3, :3], T[:3, 3]
                origin = -R.T @ t  # the camera centre in body o's frame
                dirs = d @ R
                tri = self._rays[o].intersects_first(np.tile(origin, (len(uv), 1)), dirs)
                hit = np.flatnonzero(tri >= 0)
                if len(hit):
                    nrm, off = self._planes[o]
                    nf = nrm[tri[hit]]
                    dist = (off[tri[hit]] - nf @ origin) / np.einsum("ij,ij->i", nf, dirs[hit])  # ray-plane
                    covered[hit[dist < own[hit]]] = True
            out = ~covered.reshape(m, len(offsets)).any(axis=1)
            tracker.timers.toc("occlusion", t0)
            return out

        return keep

    def refine(self, frame, poses) -> list:
        """track() on the frame of the last reset()/track(): no prediction, not taken for motion."""
        return self.track(frame, poses, _refine=True)

    def track(self, frame, poses, _refine: bool = False) -> list:
        """Refine every body's pose; `poses` is a list of 4x4 T_camera_body, one per body."""
        if not isinstance(poses, (list, tuple)) or len(poses) != self.n_bodies:
            raise InputError(f"expected a list of {self.n_bodies} poses, got {type(poses).__name__}"
                             + (f" of length {len(poses)}" if hasattr(poses, "__len__") else ""))
        frame = self.trackers[0].prepare_frame(frame)
        T0 = [check_pose(T, f"poses[{k}]") for k, T in enumerate(poses)]
        start = [tr.motion.predict(T) if tr.config.motion_prediction and not _refine else T
                 for tr, T in zip(self.trackers, T0)]
        self._poses = list(start)
        results = [None] * self.n_bodies
        for k, tr in enumerate(self.trackers):
            tr.timers.clear()
            if not tr._colour_model_ready(frame, start[k]):
                results[k] = TrackResult(T0[k], 0, 0.0, True, 0)
        active = [k for k in range(self.n_bodies) if results[k] is None]
        for k, tr in enumerate(self.trackers):
            tr.occlusion = self._occlusion_for(k)
        n_iter = [0] * self.n_bodies
        try:
            # the bodies take their correspondence iterations in turn, each seeing the others' current poses
            for i in range(max(self.trackers[k].config.n_corr_iterations for k in active) if active else 0):
                for k in active:
                    if i < self.trackers[k].config.n_corr_iterations:
                        self._poses[k], n = self.trackers[k].iterate(frame, self._poses[k], [i])
                        n_iter[k] += n
            for k in active:
                tr = self.trackers[k]
                results[k], T_final = tr.evaluate(frame, T0[k], self._poses[k], n_iter[k])
                if T_final is not None:
                    tr.update_colour_model(frame, T_final)
        finally:
            for tr in self.trackers:
                tr.occlusion = None
        return [tr._remember(r, _refine) for tr, r in zip(self.trackers, results)]  # recovery: single-body only
