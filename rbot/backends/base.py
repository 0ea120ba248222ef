"""The compute interface: one signature per stage of a frame, and the correspondence loop built on it.

A backend provides
    lines(method, histograms, frame, T, scale, view=None, occlusion=None) -> Lines | None
        valid correspondence lines at pose T (closest view, or `view`), their contour-location
        distributions; occlusion(center (M, 2), Xc (M, 3)) -> keep mask, or None
    newton_steps(method, lines, T, i) -> (T, n_steps)
        the Tikhonov-damped Newton steps of correspondence iteration i (optimizer.n_update_iterations)
    region_system(method, lines, T, i, j) -> (A (6, 6), g (6,), n_lines)
        the region modality's linear system at T in Newton step j of iteration i
    damped_step(method, T, A, g) -> (T, ok)
        the Tikhonov-damped Newton step of a summed system (several modalities)
    confidence(lines) -> float in [0, 1]
        mean inside/outside contrast of the segment probabilities (lines built at the scored pose)
    update_colour_model(method, histograms, frame, T) -> bool
        sample fg/bg pixels along the contour normals at T and update the histograms
and inherits score() (view, valid lines and confidence at a final pose, from lines() and
confidence(); the compiled backend computes it in one call), score_many() (the same for many
hypotheses of a pose search), rasterise_depth() (the other bodies' depth image for occlusion,
rbot.occlusion) and iterations(), the correspondence iterations of one frame; a backend may replace it
by a fused version when there is no timing (the compiled one does, without occlusion or with an
rbot.occlusion.OcclusionMap).
"""
from __future__ import annotations

import numpy as np


class Backend:
    name = ""

    def __eq__(self, other):  # `tracker.backend == "numba"` keeps working (it was the name before 0.2)
        if isinstance(other, str):
            return other == self.name
        return self is other

    def __hash__(self):
        return id(self)

    def __repr__(self):
        return f"<rbot backend {self.name!r}>"

    def lines(self, method, histograms, frame, T, scale, view=None, occlusion=None):
        raise NotImplementedError

    def newton_steps(self, method, lines, T, i):
        raise NotImplementedError

    def confidence(self, lines) -> float:
        raise NotImplementedError

    def update_colour_model(self, method, histograms, frame, T) -> bool:
        raise NotImplementedError

    def score(self, method, histograms, frame, T, occlusion=None, scale=1):
        """(view, number of valid lines, confidence) at pose T, lines at `scale` (1: the final pose)."""
        view = method.templates.closest_view(T)
        lines = self.lines(method, histograms, frame, T, scale, view, occlusion)
        if lines is None:
            return view, 0, 0.0
        return view, len(lines), self.confidence(lines)

    def score_many(self, method, histograms, frame, Ts, scale):
        """(contrast (K,), valid lines (K,)) of the (K, 4, 4) poses Ts, lines at `scale` (a pose search)."""
        import numpy as np

        out = [self.score(method, histograms, frame, T, None, scale)[1:] for T in Ts]
        return np.array([c for _, c in out], dtype=np.float64), np.array([n for n, _ in out], dtype=np.int64)

    def rasterise_depth(self, vertices, faces, T, intrinsics, step: int, out, front_only: bool = False) -> None:
        """Depth image of a mesh at pose T into out (h, w), cells of step px (rbot.occlusion);
        front_only: only the faces turned to the camera (for closed meshes with outward faces)."""
        from ..occlusion import rasterise_depth_numpy

        rasterise_depth_numpy(vertices, faces, T, intrinsics, step, out, front_only)

    def correspondence_iteration(self, method, histograms, frame, T, i, occlusion=None, timers=None):
        """Lines at the scale of iteration i, then its Newton steps; (T, n_steps)."""
        t0 = timers.tic() if timers else 0.0
        lines = self.lines(method, histograms, frame, T, method.config.lines.scale(i), None, occlusion)
        if timers:
            timers.toc("lines", t0)
        if lines is None or len(lines) < method.config.lines.min_valid_lines:
            return T, 0
        t0 = timers.tic() if timers else 0.0
        T, n = self.newton_steps(method, lines, T, i)
        if timers:
            timers.toc("optimisation", t0)
        return T, n

    def iterations_with_depth(self, method, histograms, frame, T, iterations, depth_modality, depth, occlusion=None,
                              timers=None):
        """The correspondence iterations with the depth modality beside the region modality: per
        iteration the region lines (without the lines the depth image shows occluded) and the
        depth correspondences, then per Newton step the sum of both systems, damped and solved;
        (T, n_steps)."""
        cfg = method.config
        n_steps = 0
        for i in iterations:
            t0 = timers.tic() if timers else 0.0
            lines = self.lines(method, histograms, frame, T, cfg.lines.scale(i), None,
                               depth_modality.lines_occlusion(depth, T, occlusion))
            points = depth_modality.correspondences(depth, T, i)
            if timers:
                timers.toc("lines", t0)
            t0 = timers.tic() if timers else 0.0
            for j in range(cfg.optimizer.n_update_iterations):
                A, g, n = np.zeros((6, 6)), np.zeros(6), 0
                if lines is not None:
                    A, g, n = self.region_system(method, lines, T, i, j)
                if points is not None:
                    A_d, g_d = depth_modality.system(points, T)
                    A, g, n = A + A_d, g + g_d, n + len(points)
                if n < cfg.lines.min_valid_lines:
                    continue
                T, ok = self.damped_step(method, T, A, g)
                n_steps += ok
            if timers:
                timers.toc("optimisation", t0)
        return T, n_steps

    def iterations(self, method, histograms, frame, T, iterations, occlusion=None, timers=None, fused=True):
        """The correspondence iterations `iterations` (indices) of one frame from pose T; (T, n_steps).
        fused=False asks for the per-iteration path even where a backend has a fused one (the two
        agree to round-off)."""
        n_steps = 0
        for i in iterations:
            T, n = self.correspondence_iteration(method, histograms, frame, T, i, occlusion, timers)
            n_steps += n
        return T, n_steps
