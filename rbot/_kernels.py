"""numba kernels of the compiled backend (rbot.backends.compiled): the per-frame hot loops. They
compute exactly what the numpy reference backend (rbot.backends.numpy_ref, with rbot.correspondence
and rbot.optimizer) computes, line by line, without temporaries; tests compare both to 1e-9.
Compiled on first use and cached on disk (numba cache=True).

Why one module of ~460 lines: the fused per-frame kernel (track_iterations) calls the line and
Newton kernels, which inline small helpers; numba compiles and caches calls within a module
together, and splitting them would only add cross-module dispatch to the hot path.
"""
from __future__ import annotations

import numpy as np
from numba import njit

_EPS_P = 1e-4


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _point_in_camera(points, normals_b, m, R, t):
    """Template point m at pose (R, t): (usable, x, y, z, unit image normal nu, nv); unusable
    when it is behind the camera or its normal is along the line of sight."""
    x = R[0, 0] * points[m, 0] + R[0, 1] * points[m, 1] + R[0, 2] * points[m, 2] + t[0]
    y = R[1, 0] * points[m, 0] + R[1, 1] * points[m, 1] + R[1, 2] * points[m, 2] + t[1]
    z = R[2, 0] * points[m, 0] + R[2, 1] * points[m, 1] + R[2, 2] * points[m, 2] + t[2]
    nu = R[0, 0] * normals_b[m, 0] + R[0, 1] * normals_b[m, 1] + R[0, 2] * normals_b[m, 2]
    nv = R[1, 0] * normals_b[m, 0] + R[1, 1] * normals_b[m, 1] + R[1, 2] * normals_b[m, 2]
    norm = np.sqrt(nu * nu + nv * nv)
    if not (z > 1e-3 and norm > 1e-6):
        return False, x, y, z, nu, nv
    return True, x, y, z, nu / norm, nv / norm


# Fast-math without "no NaN / no inf" (background distances may be inf): lets LLVM reassociate
# and vectorise the per-pixel products; measured 0.82 -> 0.73 ms per frame.
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}
# the default of occ_depth: no depth image of other bodies (no occlusion)
_NO_OCCLUSION = np.empty((0, 0))


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FAST)
def build_lines(frame, posterior_f, shift, nbins, points, normals_b, d_f, d_b, R, t, fx, fy, cx, cy,
                scale, n_seg, h_f, D, var_min, min_cont, occl_keep, distributions, segments,
                out_idx, out_c, out_n, out_k, out_dr, out_mean, out_var, out_prob, out_segf):
    """Valid correspondence lines at pose (R, t) and `scale`; fills the out_ arrays, returns the count.
    occl_keep (M,) bool: lines allowed by the occlusion test (all True for one body).
    distributions / segments: whether to fill out_mean, out_var, out_prob (the Newton steps need
    them) / out_segf (the contour contrast needs it); the others are always filled."""
    H, W = frame.shape[0], frame.shape[1]
    M = points.shape[0]
    L = n_seg * scale
    half = (L - 1) / 2.0
    Lf = h_f.shape[0]
    count = 0
    pf_pix = np.empty(L)
    seg = np.empty(n_seg)
    us = np.empty(L, np.int64)
    vs = np.empty(L, np.int64)
    prob = np.empty(D)
    h_a = np.empty(Lf)  # factor of segment probability p at template position i: h_a[i] + p h_b[i]
    h_b = np.empty(Lf)
    for i in range(Lf):
        h_a[i] = 1.0 - h_f[i]
        h_b[i] = 2.0 * h_f[i] - 1.0
    for m in range(M):
        ok, x, y, z, nu, nv = _point_in_camera(points, normals_b, m, R, t)
        if not ok:
            continue
        if not min(d_f[m], d_b[m]) * fx / (z * scale) >= min_cont:
            continue
        cu = fx * x / z + cx
        cv = fy * y / z + cy
        ru = np.floor(cu + 0.5)
        rv = np.floor(cv + 0.5)
        if ru < 0 or ru >= W or rv < 0 or rv >= H:
            continue
        if not occl_keep[m]:
            continue
        horizontal = abs(nv) < abs(nu)
        if horizontal:
            n_major, n_minor, c_major, c_minor = nu, nv, cu, cv
        else:
            n_major, n_minor, c_major, c_minor = nv, nu, cv, cu
        m0 = np.floor(c_major - half + 0.5)
        slope = n_minor / n_major
        # pixel j at major coordinate m0 + j (m0 + L - 1 - j against the normal); the minor
        # coordinate is monotone in it, so the line is inside the image iff both ends are
        first = m0 if n_major > 0 else m0 + (L - 1)
        step = 1.0 if n_major > 0 else -1.0
        last = first + step * (L - 1)
        lo_mi = np.floor(c_minor + slope * (first - c_major) + 0.5)
        hi_mi = np.floor(c_minor + slope * (last - c_major) + 0.5)
        size_major, size_minor = (W, H) if horizontal else (H, W)
        if (min(first, last) < 0 or max(first, last) >= size_major
                or min(lo_mi, hi_mi) < 0 or max(lo_mi, hi_mi) >= size_minor):
            continue
        # two passes, pixel coordinates then colour look-ups: the look-ups of a line then issue
        # independently (one fused pass measured 2.8x slower than this, per-pixel bounds checks 1.6x)
        for j in range(L):
            major = first + step * j
            minor = np.floor(c_minor + slope * (major - c_major) + 0.5)
            if horizontal:
                us[j], vs[j] = np.int64(major), np.int64(minor)
            else:
                us[j], vs[j] = np.int64(minor), np.int64(major)
        for j in range(L):
            r = frame[vs[j], us[j], 0] >> shift
            g = frame[vs[j], us[j], 1] >> shift
            b = frame[vs[j], us[j], 2] >> shift
            p = posterior_f[(np.int64(r) * nbins + np.int64(g)) * nbins + np.int64(b)]
            pf_pix[j] = min(max(p, _EPS_P), 1.0 - _EPS_P)
        if scale == 1:
            for s in range(n_seg):
                seg[s] = pf_pix[s]
        else:
            for s in range(n_seg):
                f = 1.0
                bb = 1.0
                for q in range(scale):
                    p = pf_pix[s * scale + q]
                    f *= p
                    bb *= 1.0 - p
                tot = f + bb
                seg[s] = f / tot if tot > 0 else 0.5
        if distributions:
            # p(d) = prod_i (P_f h_f(x_i) + P_b h_b(x_i)): factors >= 0.5 - amplitude > 0, at most
            # distribution_length x function_length of them, far from underflow in float64
            tot = 0.0
            for d in range(D):
                acc = 1.0
                for i in range(Lf):
                    acc *= h_a[i] + seg[d + i] * h_b[i]
                prob[d] = acc
                tot += acc
            mean = 0.0
            sq = 0.0
            for d in range(D):
                p = prob[d] / tot
                out_prob[count, d] = p
                r = d - (D - 1) / 2.0
                mean += p * r
                sq += p * r * r
            out_mean[count] = mean
            out_var[count] = max(sq - mean * mean, var_min)
        if segments:
            for s in range(n_seg):
                out_segf[count, s] = seg[s]
        out_idx[count] = m
        out_c[count, 0] = cu
        out_c[count, 1] = cv
        out_n[count, 0] = nu
        out_n[count, 1] = nv
        out_k[count] = abs(n_major) / scale
        out_dr[count] = (m0 + half - c_major) / n_major
        count += 1
    return count


@njit(cache=True, nogil=True, error_model="numpy")
def _solve6(A, b):
    """Gaussian elimination with partial pivoting; returns (x, ok)."""
    n = 6
    M = A.copy()
    x = b.copy()
    for col in range(n):
        piv = col
        best = abs(M[col, col])
        for r in range(col + 1, n):
            if abs(M[r, col]) > best:
                best = abs(M[r, col])
                piv = r
        if not best > 1e-300:
            return x, False
        if piv != col:
            for c in range(n):
                tmp = M[col, c]
                M[col, c] = M[piv, c]
                M[piv, c] = tmp
            tmp = x[col]
            x[col] = x[piv]
            x[piv] = tmp
        for r in range(col + 1, n):
            f = M[r, col] / M[col, col]
            for c in range(col, n):
                M[r, c] -= f * M[col, c]
            x[r] -= f * x[col]
    for r in range(n - 1, -1, -1):
        s = x[r]
        for c in range(r + 1, n):
            s -= M[r, c] * x[c]
        x[r] = s / M[r, r]
    for r in range(n):
        if not np.isfinite(x[r]):
            return x, False
    return x, True


@njit(cache=True, nogil=True, error_model="numpy")
def _apply_update(T, theta):
    wx, wy, wz = theta[0], theta[1], theta[2]
    th2 = wx * wx + wy * wy + wz * wz
    th = np.sqrt(th2)
    if th < 1e-8:
        a = 1.0
        b = 0.5
    else:
        a = np.sin(th) / th
        b = (1.0 - np.cos(th)) / th2
    K = np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])
    Rd = np.eye(3) + a * K + b * (K @ K)
    D = np.eye(4)
    D[:3, :3] = Rd
    D[:3, 3] = Rd @ theta[3:]
    return T @ D


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FAST)
def region_system(T, points, idx, c, n, k, dr, mean, var, prob, count, weight, fx, fy, cx, cy, use_global,
                  learning_rate):
    """The region modality's linear system at pose T: (A (6, 6) the negative Hessian, g (6,) the
    gradient of the log-likelihood, the number of lines that took part); use_global: the
    Gaussian (global) derivative, else the local finite difference of the log distribution."""
    D = prob.shape[1]
    J = np.empty(6)
    A = np.zeros((6, 6))
    g = np.zeros(6)
    kept = 0
    R = T[:3, :3]
    for q in range(count):
        m = idx[q]
        X0, X1, X2 = points[m, 0], points[m, 1], points[m, 2]
        x = R[0, 0] * X0 + R[0, 1] * X1 + R[0, 2] * X2 + T[0, 3]
        y = R[1, 0] * X0 + R[1, 1] * X1 + R[1, 2] * X2 + T[1, 3]
        z = R[2, 0] * X0 + R[2, 1] * X1 + R[2, 2] * X2 + T[2, 3]
        iz = 1.0 / z
        u = fx * x * iz + cx
        v = fy * y * iz + cy
        nu, nv, kk = n[q, 0], n[q, 1], k[q]
        delta = kk * (nu * (u - c[q, 0]) + nv * (v - c[q, 1]) - dr[q])
        if use_global:
            dl = (mean[q] - delta) / var[q]
        else:
            cc = delta + (D - 1) / 2.0
            hi = np.int64(np.floor(cc)) + 1
            lo = hi - 1
            if lo < 0 or hi >= D:
                continue
            dl = learning_rate * np.log(prob[q, hi] / prob[q, lo]) / var[q]
        kept += 1
        a0 = kk * nu * fx * iz
        a1 = kk * nv * fy * iz
        a2 = -kk * (nu * fx * x + nv * fy * y) * iz * iz
        b0 = a0 * R[0, 0] + a1 * R[1, 0] + a2 * R[2, 0]
        b1 = a0 * R[0, 1] + a1 * R[1, 1] + a2 * R[2, 1]
        b2 = a0 * R[0, 2] + a1 * R[1, 2] + a2 * R[2, 2]
        J[0] = X1 * b2 - X2 * b1
        J[1] = X2 * b0 - X0 * b2
        J[2] = X0 * b1 - X1 * b0
        J[3] = b0
        J[4] = b1
        J[5] = b2
        w = weight[q]
        wh = w / var[q]
        for r in range(6):
            g[r] += w * dl * J[r]
            for s in range(r, 6):
                A[r, s] += wh * J[r] * J[s]
    for r in range(1, 6):
        for s in range(r):
            A[r, s] = A[s, r]
    return A, g, kept


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FAST)
def damped_step(T, A, g, lam_r, lam_t):
    """The Tikhonov-damped Newton step of the summed system (A + diag(lam_r I3, lam_t I3)) theta = g
    applied to T: (new T, True), or (T, False) when it cannot be solved or leaves the pose invalid."""
    for r in range(3):
        A[r, r] += lam_r
        A[r + 3, r + 3] += lam_t
    theta, ok = _solve6(A, g)
    if not ok:
        return T, False
    Tn = _apply_update(T, theta)
    good = Tn[2, 3] > 0
    for r in range(4):
        for s in range(4):
            if not np.isfinite(Tn[r, s]):
                good = False
    if not good:
        return T, False
    return Tn, True


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FAST)
def newton_updates(T, points, idx, c, n, k, dr, mean, var, prob, count, weight, fx, fy, cx, cy,
                   n_update, n_global, learning_rate, lam_r, lam_t, min_valid):
    """The Newton steps of one correspondence iteration (region modality alone); returns (T, steps taken)."""
    steps = 0
    for j in range(n_update):
        A, g, kept = region_system(T, points, idx, c, n, k, dr, mean, var, prob, count, weight, fx, fy, cx, cy,
                                   j < n_global, learning_rate)
        if kept < min_valid:
            continue
        T, ok = damped_step(T, A, g, lam_r, lam_t)
        if ok:
            steps += 1
    return T, steps


@njit(cache=True, nogil=True, error_model="numpy")
def histogram_counts(frame, shift, nbins, points, normals_b, d_f, d_b, R, t, fx, fy, cx, cy, lu, lc,
                     counts_f, counts_b, touched):
    """Add to counts_f / counts_b (nbins**3,) the colour bins of the pixels sampled along each
    template point's normal at pose (R, t): c -+ (lu + s) n, s = 0 .. min(round(d fx / z - 2 lu), lc) - 1
    for the foreground (d_f, inwards) and background (d_b, outwards) sides, inside the image.
    Each bin that goes from empty to counted is listed once in `touched`; returns how many."""
    H, W = frame.shape[0], frame.shape[1]
    n_touched = 0
    n_steps = np.int64(np.ceil(lc))
    bins = np.empty(n_steps, np.int64)
    for m in range(points.shape[0]):
        ok, x, y, z, nu, nv = _point_in_camera(points, normals_b, m, R, t)
        if not ok:
            continue
        cu = fx * x / z + cx
        cv = fy * y / z + cy
        fpx = fx / z
        for side in range(2):
            d = d_f[m] if side == 0 else d_b[m]
            sign = -1.0 if side == 0 else 1.0
            counts = counts_f if side == 0 else counts_b
            cnt = np.floor(min(d * fpx - 2.0 * lu, lc) + 0.5) if np.isfinite(d) else np.floor(lc + 0.5)
            n = np.int64(min(max(cnt, 0.0), n_steps))
            if n == 0:
                continue
            # the samples lie on a straight line: all inside the image iff both ends are
            u0 = np.floor(cu + sign * lu * nu + 0.5)
            v0 = np.floor(cv + sign * lu * nv + 0.5)
            u1 = np.floor(cu + sign * (lu + n - 1) * nu + 0.5)
            v1 = np.floor(cv + sign * (lu + n - 1) * nv + 0.5)
            inside = min(u0, u1) >= 0 and max(u0, u1) < W and min(v0, v1) >= 0 and max(v0, v1) < H
            k = 0
            for s in range(n):
                u = np.floor(cu + sign * (lu + s) * nu + 0.5)
                v = np.floor(cv + sign * (lu + s) * nv + 0.5)
                if not inside and (u < 0 or u >= W or v < 0 or v >= H):
                    continue
                ui = np.int64(u)
                vi = np.int64(v)
                r = np.int64(frame[vi, ui, 0] >> shift)
                g = np.int64(frame[vi, ui, 1] >> shift)
                b = np.int64(frame[vi, ui, 2] >> shift)
                bins[k] = (r * nbins + g) * nbins + b
                k += 1
            for s in range(k):
                bin_ = bins[s]
                if counts_f[bin_] == 0 and counts_b[bin_] == 0:
                    touched[n_touched] = bin_
                    n_touched += 1
                counts[bin_] += 1.0
    return n_touched


@njit(cache=True, nogil=True, error_model="numpy")
def update_histograms_sparse(raw_fg, raw_bg, posterior_f, counts_f, counts_b, touched, n_touched, rate, scale):
    """Equal learning rates on both sides: H <- (1 - rate) H + rate C / sum(C) with H = scale * raw,
    in O(touched bins): the decay goes into the common scale, and only touched bins change their
    posterior. Clears the touched counts. Returns (updated, new scale)."""
    tf = 0.0
    tb = 0.0
    for j in range(n_touched):
        tf += counts_f[touched[j]]
        tb += counts_b[touched[j]]
    if tf == 0 or tb == 0:
        for j in range(n_touched):
            counts_f[touched[j]] = 0.0
            counts_b[touched[j]] = 0.0
        return False, scale
    new_scale = scale * (1.0 - rate)
    wf = rate / (tf * new_scale)
    wb = rate / (tb * new_scale)
    for j in range(n_touched):
        i = touched[j]
        raw_fg[i] += wf * counts_f[i]
        raw_bg[i] += wb * counts_b[i]
        s = raw_fg[i] + raw_bg[i]
        posterior_f[i] = raw_fg[i] / s if s > 0 else 0.5
        counts_f[i] = 0.0
        counts_b[i] = 0.0
    if new_scale < 1e-100:
        for i in range(raw_fg.shape[0]):
            raw_fg[i] *= new_scale
            raw_bg[i] *= new_scale
        new_scale = 1.0
    return True, new_scale


@njit(cache=True, nogil=True, error_model="numpy")
def update_histograms(fg, bg, posterior_f, fg_counts, bg_counts, rate_f, rate_b, replace):
    """H <- (1 - rate) H + rate C / sum(C) for both sides and p_f = H_f / (H_f + H_b) (0.5 if empty).
    Returns False (and changes nothing) when a side has no pixel."""
    tf = fg_counts.sum()
    tb = bg_counts.sum()
    if tf == 0 or tb == 0:
        return False
    af = 1.0 if replace else rate_f
    ab = 1.0 if replace else rate_b
    wf = af / tf
    wb = ab / tb
    if af == ab and not replace:
        # equal rates: an untouched bin decays on both sides alike, so its posterior is unchanged
        keep = 1.0 - af
        for i in range(fg.shape[0]):
            fg[i] *= keep
            bg[i] *= keep
        for i in range(fg.shape[0]):
            cf = fg_counts[i]
            cb = bg_counts[i]
            if cf > 0 or cb > 0:
                fg[i] += wf * cf
                bg[i] += wb * cb
                s = fg[i] + bg[i]
                posterior_f[i] = fg[i] / s if s > 0 else 0.5
        return True
    for i in range(fg.shape[0]):
        fg[i] = (1.0 - af) * fg[i] + wf * fg_counts[i]
        bg[i] = (1.0 - ab) * bg[i] + wb * bg_counts[i]
        s = fg[i] + bg[i]
        posterior_f[i] = fg[i] / s if s > 0 else 0.5
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def contour_contrast(seg_f, k, delta_r, count):
    """Mean over lines of mean P_f of the 6 segments inside the contour minus the 6 outside it
    (the contour at delta = -k delta_r segments from each line's centre)."""
    nseg = seg_f.shape[1]
    total = 0.0
    for q in range(count):
        pos = np.int64(np.floor(-k[q] * delta_r[q] + nseg / 2.0 + 0.5))
        acc = 0.0
        for o in range(1, 7):
            acc += seg_f[q, min(max(pos - o, 0), nseg - 1)] - seg_f[q, min(max(pos + o - 1, 0), nseg - 1)]
        total += acc / 6.0
    return total / count if count > 0 else 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def closest_view(orientations, R, t):
    """Index of the view whose direction best matches R^T t (the body seen from the camera)."""
    o0 = R[0, 0] * t[0] + R[1, 0] * t[1] + R[2, 0] * t[2]
    o1 = R[0, 1] * t[0] + R[1, 1] * t[1] + R[2, 1] * t[2]
    o2 = R[0, 2] * t[0] + R[1, 2] * t[1] + R[2, 2] * t[2]
    best = -1e300
    arg = 0
    for v in range(orientations.shape[0]):
        s = orientations[v, 0] * o0 + orientations[v, 1] * o1 + orientations[v, 2] * o2
        if s > best:
            best = s
            arg = v
    return arg


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _covered(depth, step, radius, cu, cv, z):
    """rbot.occlusion.OcclusionMap for one line: is its centre or a cross point nearer-covered?"""
    h, w = depth.shape
    for o in range(5):
        du = radius if o == 1 else (-radius if o == 2 else 0.0)
        dv = radius if o == 3 else (-radius if o == 4 else 0.0)
        j = np.floor((cu + du + 0.5) / step)
        i = np.floor((cv + dv + 0.5) / step)
        if j >= 0 and j < w and i >= 0 and i < h and depth[np.int64(i), np.int64(j)] < z:
            return True
    return False


@njit(cache=True, nogil=True, error_model="numpy")
def score_pose(frame, posterior_f, shift, nbins, centers, normals, d_f, d_b, orientations, R, t,
               fx, fy, cx, cy, n_lines, n_seg, h_f, D, var_min, min_cont, scale=1,
               occ_depth=_NO_OCCLUSION, occ_step=4, occ_radius=0.0):
    """The final-pose evaluation of one body in one call: closest view, lines at `scale`
    (build_lines, without the lines another body covers in occ_depth) and their contour contrast.
    Returns (view, valid lines, contrast)."""
    v = closest_view(orientations, R, t)
    keep = np.ones(n_lines, dtype=np.bool_)
    if occ_depth.shape[0] > 0:
        for m in range(n_lines):
            ok, x, y, z, _, _ = _point_in_camera(centers[v], normals[v], m, R, t)
            keep[m] = not (ok and _covered(occ_depth, occ_step, occ_radius, fx * x / z + cx, fy * y / z + cy, z))
    out_segf = np.empty((n_lines, n_seg))
    out_k = np.empty(n_lines)
    out_dr = np.empty(n_lines)
    count = build_lines(frame, posterior_f, shift, nbins, centers[v, :n_lines], normals[v, :n_lines],
                        d_f[v, :n_lines], d_b[v, :n_lines], R, t, fx, fy, cx, cy, scale, n_seg, h_f, D,
                        var_min, min_cont, keep, False, True, np.empty(n_lines, np.int64), np.empty((n_lines, 2)),
                        np.empty((n_lines, 2)), out_k, out_dr, np.empty(0), np.empty(0), np.empty((0, D)), out_segf)
    return v, count, contour_contrast(out_segf, out_k, out_dr, count)


@njit(cache=True, nogil=True, error_model="numpy")
def score_poses(frame, posterior_f, shift, nbins, centers, normals, d_f, d_b, orientations, Ts,
                fx, fy, cx, cy, n_lines, n_seg, h_f, D, var_min, min_cont, scale, out_contrast, out_count):
    """score_pose for each of the (K, 4, 4) poses Ts (hypotheses of a pose search), lines at `scale`."""
    for k in range(Ts.shape[0]):
        R = Ts[k, :3, :3].copy()
        t = Ts[k, :3, 3].copy()
        _, out_count[k], out_contrast[k] = score_pose(frame, posterior_f, shift, nbins, centers, normals, d_f, d_b,
                                                      orientations, R, t, fx, fy, cx, cy, n_lines, n_seg, h_f, D,
                                                      var_min, min_cont, scale)


@njit(cache=True, nogil=True, error_model="numpy")
def rasterise_depth(vertices, faces, R, t, fx, fy, cx, cy, step, out, front_only=False):
    """rbot.occlusion.rasterise_depth_numpy, compiled: the same cells, tests and depths.
    front_only: skip the faces turned away from the camera (positive image-plane area), which a
    closed mesh with outward faces hides behind its front faces."""
    n = vertices.shape[0]
    u = np.empty(n)
    v = np.empty(n)
    z = np.empty(n)
    for k in range(n):
        x = R[0, 0] * vertices[k, 0] + R[0, 1] * vertices[k, 1] + R[0, 2] * vertices[k, 2] + t[0]
        y = R[1, 0] * vertices[k, 0] + R[1, 1] * vertices[k, 1] + R[1, 2] * vertices[k, 2] + t[1]
        zz = R[2, 0] * vertices[k, 0] + R[2, 1] * vertices[k, 1] + R[2, 2] * vertices[k, 2] + t[2]
        zs = zz if zz > 1e-3 else 1.0
        u[k] = fx * x / zs + cx
        v[k] = fy * y / zs + cy
        z[k] = zz
    h, w = out.shape
    off = (step - 1) / 2.0
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        if not (z[a] > 1e-3 and z[b] > 1e-3 and z[c] > 1e-3):
            continue
        u0, u1, u2, v0, v1, v2 = u[a], u[b], u[c], v[a], v[b], v[c]
        area = (u1 - u0) * (v2 - v0) - (v1 - v0) * (u2 - u0)
        if area == 0.0 or (front_only and area > 0.0):
            continue
        j0 = max(np.int64(np.ceil((min(u0, u1, u2) - off) / step)), 0)
        j1 = min(np.int64(np.floor((max(u0, u1, u2) - off) / step)), w - 1)
        i0 = max(np.int64(np.ceil((min(v0, v1, v2) - off) / step)), 0)
        i1 = min(np.int64(np.floor((max(v0, v1, v2) - off) / step)), h - 1)
        for i in range(i0, i1 + 1):
            pv = i * step + off
            for j in range(j0, j1 + 1):
                pu = j * step + off
                e0 = (u2 - u1) * (pv - v1) - (v2 - v1) * (pu - u1)
                e1 = (u0 - u2) * (pv - v2) - (v0 - v2) * (pu - u2)
                e2 = (u1 - u0) * (pv - v0) - (v1 - v0) * (pu - u0)
                if area > 0:
                    inside = e0 >= 0 and e1 >= 0 and e2 >= 0
                else:
                    inside = e0 <= 0 and e1 <= 0 and e2 <= 0
                if inside:
                    d = area / (e0 / z[a] + e1 / z[b] + e2 / z[c])
                    if d < out[i, j]:
                        out[i, j] = d


@njit(cache=True, nogil=True, error_model="numpy")
def line_weights(weight, k, count, sds, i, var_min):
    """weight[:count] of correspondence iteration i: 1 (SRT3D), or ICG's var_min / (k^2 sd_i^2)."""
    if sds.shape[0] > 0:
        sd = sds[i] if i < sds.shape[0] else sds[sds.shape[0] - 1]
        for q in range(count):
            weight[q] = var_min / (k[q] * k[q] * sd * sd)
    else:
        for q in range(count):
            weight[q] = 1.0


@njit(cache=True, nogil=True, error_model="numpy")
def line_buffers(n_lines, D, n_seg):
    """The output arrays of build_lines for n_lines lines (no segment probabilities) and their weights."""
    return (np.empty(n_lines, np.int64), np.empty((n_lines, 2)), np.empty((n_lines, 2)), np.empty(n_lines),
            np.empty(n_lines), np.empty(n_lines), np.empty(n_lines), np.empty((n_lines, D)), np.empty((0, n_seg)),
            np.empty(n_lines))


@njit(cache=True, nogil=True, error_model="numpy")
def track_iterations(frame, posterior_f, shift, nbins, centers, normals, d_f, d_b, orientations, T,
                     fx, fy, cx, cy, n_lines, scales, n_corr, n_seg, h_f, D, var_min, min_cont,
                     sds, n_update, n_global, learning_rate, lam_r, lam_t, min_valid, first=0,
                     occ_depth=_NO_OCCLUSION, occ_step=4, occ_radius=0.0):
    """Correspondence iterations first..n_corr-1 of one frame for one body: closest view, lines and
    distributions (build_lines), Newton steps (newton_updates). With a depth image of the other bodies
    (occ_depth, rbot.occlusion), lines they cover are dropped in every iteration. Returns (T, steps)."""
    keep = np.ones(n_lines, dtype=np.bool_)
    occluded = occ_depth.shape[0] > 0
    out_idx, out_c, out_n, out_k, out_dr, out_mean, out_var, out_prob, out_segf, weight = line_buffers(
        n_lines, D, n_seg)
    steps = 0
    for i in range(first, n_corr):
        scale = scales[i] if i < scales.shape[0] else scales[scales.shape[0] - 1]
        R = T[:3, :3].copy()
        t = T[:3, 3].copy()
        v = closest_view(orientations, R, t)
        if occluded:
            for m in range(n_lines):
                ok, x, y, z, _, _ = _point_in_camera(centers[v], normals[v], m, R, t)
                keep[m] = not (ok and _covered(occ_depth, occ_step, occ_radius, fx * x / z + cx, fy * y / z + cy, z))
        count = build_lines(frame, posterior_f, shift, nbins, centers[v, :n_lines], normals[v, :n_lines],
                            d_f[v, :n_lines], d_b[v, :n_lines], R, t, fx, fy, cx, cy, scale, n_seg, h_f, D,
                            var_min, min_cont, keep, True, False, out_idx, out_c, out_n, out_k, out_dr, out_mean,
                            out_var, out_prob, out_segf)
        if count < min_valid:
            continue
        line_weights(weight, out_k, count, sds, i, var_min)
        T, n = newton_updates(T, centers[v, :n_lines], out_idx, out_c, out_n, out_k, out_dr, out_mean, out_var,
                              out_prob, count, weight, fx, fy, cx, cy, n_update, n_global, learning_rate,
                              lam_r, lam_t, min_valid)
        steps += n
    return T, steps
