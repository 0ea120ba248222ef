"""The numpy reference backend: the method written out in array operations (see docs/algorithm)."""
from __future__ import annotations

import numpy as np

from ..correspondence import Lines, distributions, line_pixels, moments, segment_probabilities
from ..method import Projection
from ..optimizer import apply_update, local_derivative, newton_step, residuals_and_jacobian
from .base import Backend


def valid_projection(method, T, scale, view=None, occlusion=None):
    """Projection at T and the mask of lines that may be used at this scale: in front, with a
    normal, fg/bg distances of at least min_continuous_distance segments, centre inside the image,
    and not covered by another body (occlusion)."""
    cfg, cam = method.config, method.intrinsics
    proj = Projection(method.templates, T, cfg.lines.n_lines, cam, view)
    ok = proj.ok.copy()
    z = np.where(ok, proj.z, 1.0)
    ok &= np.minimum(proj.d_f, proj.d_b) * cam.fx / (z * scale) >= cfg.lines.min_continuous_distance
    c = proj.center
    cu, cv = np.floor(c[:, 0] + 0.5), np.floor(c[:, 1] + 0.5)
    ok &= (cu >= 0) & (cu < cam.width) & (cv >= 0) & (cv < cam.height)
    if occlusion is not None and ok.any():
        sel = np.flatnonzero(ok)
        ok[sel] &= occlusion(c[sel], proj.Xc[sel])
    return proj, ok


class NumpyBackend(Backend):
    name = "numpy"

    def lines(self, method, histograms, frame, T, scale, view=None, occlusion=None):
        cfg, cam = method.config, method.intrinsics
        proj, ok = valid_projection(method, T, scale, view, occlusion)
        sel = np.flatnonzero(ok)
        if len(sel) == 0:
            return None
        c = proj.center
        W, H = cam.width, cam.height
        nseg = cfg.lines.n_segments
        u, v, k, delta_r = line_pixels(c[sel], proj.normal[sel], scale, nseg)
        inside = ((u.min(axis=1) >= 0) & (u.max(axis=1) < W) & (v.min(axis=1) >= 0) & (v.max(axis=1) < H))
        if not inside.all():
            sel, u, v, k, delta_r = sel[inside], u[inside], v[inside], k[inside], delta_r[inside]
            if len(sel) == 0:
                return None
        pix = frame[v, u]
        pf = histograms.posterior(pix)
        np.clip(pf, 1e-4, 1.0 - 1e-4, out=pf)
        seg_f = segment_probabilities(pf, scale, nseg)
        logp = distributions(seg_f, method.h_f, cfg.lines.distribution_length)
        mean, var = moments(logp, method.var_min)
        return Lines(points_body=proj.points[sel], center=c[sel], normal=proj.normal[sel], k=k, delta_r=delta_r,
                     mean=mean, variance=var, prob=np.exp(logp), seg_f=seg_f, scale=scale)

    def region_system(self, method, lines, T, i, j):
        cfg, cam = method.config, method.intrinsics
        weight = method.line_weights(lines, i)
        delta, J = residuals_and_jacobian(lines, T, cam.fx, cam.fy, cam.cx, cam.cy)
        if j < cfg.optimizer.n_global_iterations:
            dl = (lines.mean - delta) / lines.variance
            keep = np.ones(len(delta), dtype=bool)
        else:
            dl, keep = local_derivative(lines, delta, cfg.optimizer.learning_rate)
        w_h = np.where(keep, weight / lines.variance, 0.0)
        return (J.T * w_h) @ J, J.T @ (weight * dl), int(keep.sum())

    def damped_step(self, method, T, A, g):
        opt = method.config.optimizer
        theta = newton_step(g, -A, opt.tikhonov_rotation, opt.tikhonov_translation)
        if theta is None:
            return T, False
        T_new = apply_update(T, theta)
        if not np.all(np.isfinite(T_new)) or T_new[2, 3] <= 0:
            return T, False
        return T_new, True

    def newton_steps(self, method, lines, T, i):
        cfg = method.config
        n = 0
        for j in range(cfg.optimizer.n_update_iterations):
            A, g, kept = self.region_system(method, lines, T, i, j)
            if kept < cfg.lines.min_valid_lines:
                continue
            T, ok = self.damped_step(method, T, A, g)
            n += ok
        return T, n

    def confidence(self, lines) -> float:
        delta = -lines.k * lines.delta_r
        nseg = lines.seg_f.shape[1]
        pos = np.floor(delta + nseg / 2.0 + 0.5).astype(np.intp)  # first segment outside the contour
        offs = np.arange(1, 7)
        inner = np.clip(pos[:, None] - offs, 0, nseg - 1)
        outer = np.clip(pos[:, None] + offs - 1, 0, nseg - 1)
        rows = np.arange(len(delta))[:, None]
        contrast = lines.seg_f[rows, inner].mean(axis=1) - lines.seg_f[rows, outer].mean(axis=1)
        return float(np.clip(contrast.mean(), 0.0, 1.0))

    def update_colour_model(self, method, histograms, frame, T) -> bool:
        cfg, cam = method.config, method.intrinsics
        lu, lc = cfg.histograms.unconsidered_line_length, cfg.histograms.considered_line_length
        h = histograms
        rate_f = cfg.histograms.learning_rate_f if h.initialized else 1.0
        rate_b = cfg.histograms.learning_rate_b if h.initialized else 1.0
        proj = Projection(method.templates, T, cfg.lines.n_lines, cam)
        ok = proj.ok
        if not ok.any():
            return False
        c, n = proj.center[ok], proj.normal[ok]
        fpx = cam.fx / proj.z[ok]
        steps = np.arange(int(np.ceil(lc)))
        out = []
        for d, sign in ((proj.d_f[ok], -1.0), (proj.d_b[ok], 1.0)):
            count = np.floor(np.minimum(np.where(np.isfinite(d), d * fpx, np.inf) - 2 * lu, lc) + 0.5)
            pos = c[:, None, :] + sign * (lu + steps)[None, :, None] * n[:, None, :]
            u = np.floor(pos[..., 0] + 0.5).astype(np.intp)
            v = np.floor(pos[..., 1] + 0.5).astype(np.intp)
            m = (steps[None, :] < count[:, None]) & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
            out.append(frame[v[m], u[m]])
        return h.update(out[0], out[1], rate_f, rate_b)
