"""numba kernels of the template generator (rbot.template_generation): the silhouette of a view
as 2-D geometry, without ray casting.

A view's silhouette is where the projected triangles cover the image. Coverage (how many projected
triangles lie over a point) changes only across projected mesh edges, by +-1 per adjacent face
(+-2 across a fold, 0 between two faces that continue each other): so the edges with a non-zero
change are the silhouette edges, and the coverage along any line follows from its crossings with
them. Per view we keep those edges in a uniform grid of G x G cells and the coverage at every
grid corner (a sweep along the grid lines); a point's coverage is its cell corner's plus the
crossings on the way from the corner, and the first change of "covered" along a line is found by
walking its cells. Compiled on first use and cached on disk (numba cache=True).
"""
from __future__ import annotations

import numpy as np
from numba import njit

GRID = 64
_GRID_SHIFT = 0.3819660112501051  # 2 - golden ratio


@njit(cache=True, nogil=True, error_model="numpy")
def view_silhouette(V, faces, face_edge, face_orient, edges, R_bc, centre, focal, half_image):
    """Silhouette edges of the view with camera at `centre` (body frame, m), rotation R_bc
    (body-from-camera), focal length `focal` px, principal point 0.

    V (nV, 3) body-frame vertices; faces (F, 3); face_edge (F, 3) the unique-edge index of each
    face's edges (v0v1, v1v2, v2v0); face_orient (F, 3) +1 where the face runs along the unique
    edge (edges[e, 0] -> edges[e, 1]), -1 against it; edges (nE, 2).
    Returns ends (K, 2) vertex indices, seg (K, 4) projected end points (u_a, v_a, u_b, v_b) px,
    weight (K,) coverage change when crossing a -> b from its right to its left (cross(b - a,
    move) > 0), origin (2,), cell (px), cell_start (G*G + 1,), cell_items, corner (G+1, G+1)
    coverage at the grid corners origin + (i, j) * cell (i along u, j along v)."""
    nv = V.shape[0]
    uv = np.empty((nv, 2))
    for i in range(nv):
        x = (V[i, 0] - centre[0]) * R_bc[0, 0] + (V[i, 1] - centre[1]) * R_bc[1, 0] + (V[i, 2] - centre[2]) * R_bc[2, 0]
        y = (V[i, 0] - centre[0]) * R_bc[0, 1] + (V[i, 1] - centre[1]) * R_bc[1, 1] + (V[i, 2] - centre[2]) * R_bc[2, 1]
        z = (V[i, 0] - centre[0]) * R_bc[0, 2] + (V[i, 1] - centre[1]) * R_bc[1, 2] + (V[i, 2] - centre[2]) * R_bc[2, 2]
        uv[i, 0] = focal * x / z
        uv[i, 1] = focal * y / z
    weight_all = np.zeros(edges.shape[0], np.int64)
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        area = ((uv[b, 0] - uv[a, 0]) * (uv[c, 1] - uv[a, 1])
                - (uv[b, 1] - uv[a, 1]) * (uv[c, 0] - uv[a, 0]))
        s = 1 if area > 0 else (-1 if area < 0 else 0)
        if s != 0:
            for k in range(3):
                weight_all[face_edge[f, k]] += s * face_orient[f, k]
    n_sil = 0
    for e in range(edges.shape[0]):
        if weight_all[e] != 0:
            n_sil += 1
    ends = np.empty((n_sil, 2), np.int64)
    seg = np.empty((n_sil, 4))
    weight = np.empty(n_sil, np.int64)
    k = 0
    lo_u, lo_v, hi_u, hi_v = -half_image, -half_image, half_image, half_image
    for e in range(edges.shape[0]):
        if weight_all[e] != 0:
            i, j = edges[e, 0], edges[e, 1]
            ends[k, 0], ends[k, 1] = i, j
            seg[k, 0], seg[k, 1], seg[k, 2], seg[k, 3] = uv[i, 0], uv[i, 1], uv[j, 0], uv[j, 1]
            weight[k] = weight_all[e]
            lo_u = min(lo_u, uv[i, 0], uv[j, 0])
            hi_u = max(hi_u, uv[i, 0], uv[j, 0])
            lo_v = min(lo_v, uv[i, 1], uv[j, 1])
            hi_v = max(hi_v, uv[i, 1], uv[j, 1])
            k += 1
    G = GRID
    # the grid lines fall at an irrational fraction of a cell from the box's round numbers, so that
    # no grid line runs exactly along an edge of a symmetric mesh seen along its symmetry plane (a
    # corner on an edge would be counted both in the corner's coverage and on the way from it)
    cell = (max(hi_u - lo_u, hi_v - lo_v) + 2.0) / (G - 1)
    origin = np.array([lo_u - 1.0 - _GRID_SHIFT * cell, lo_v - 1.0 - _GRID_SHIFT * cell])
    # edges into every cell their box touches (closed cells, so that an edge through a cell's border is in both)
    count = np.zeros(G * G + 1, np.int64)
    for k in range(n_sil):
        i0, i1, j0, j1 = _cell_range(seg, k, origin, cell, G)
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                count[j * G + i + 1] += 1
    cell_start = np.cumsum(count)
    items = np.empty(cell_start[-1], np.int64)
    fill = cell_start[:-1].copy()
    for k in range(n_sil):
        i0, i1, j0, j1 = _cell_range(seg, k, origin, cell, G)
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                items[fill[j * G + i]] = k
                fill[j * G + i] += 1
    # coverage at the corners: sweep each grid line v = origin_v + j * cell in +u from coverage 0
    corner = np.zeros((G + 1, G + 2), np.int64)
    for k in range(n_sil):
        au, av, bu, bv = seg[k, 0], seg[k, 1], seg[k, 2], seg[k, 3]
        delta = weight[k] if bv < av else -weight[k]  # moving +u crosses a->b leftwards iff b is above
        j0 = max(int(np.floor((min(av, bv) - origin[1]) / cell)), 0)
        j1 = min(int(np.ceil((max(av, bv) - origin[1]) / cell)), G)
        for j in range(j0, j1 + 1):
            vj = origin[1] + j * cell
            if (av > vj) != (bv > vj):
                uc = au + (vj - av) * (bu - au) / (bv - av)
                i = int(np.floor((uc - origin[0]) / cell)) + 1  # first corner strictly right of the crossing
                i = min(max(i, 0), G + 1)
                corner[j, i] += delta
    for j in range(G + 1):
        for i in range(1, G + 2):
            corner[j, i] += corner[j, i - 1]
    return ends, seg, weight, origin, cell, cell_start, items, np.ascontiguousarray(corner[:, :G + 1])


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _cell_range(seg, k, origin, cell, G):
    eps = 1e-9 * cell
    i0 = int(np.floor((min(seg[k, 0], seg[k, 2]) - eps - origin[0]) / cell))
    i1 = int(np.floor((max(seg[k, 0], seg[k, 2]) + eps - origin[0]) / cell))
    j0 = int(np.floor((min(seg[k, 1], seg[k, 3]) - eps - origin[1]) / cell))
    j1 = int(np.floor((max(seg[k, 1], seg[k, 3]) + eps - origin[1]) / cell))
    return max(i0, 0), min(i1, G - 1), max(j0, 0), min(j1, G - 1)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _crossing(seg, k, pu, pv, du, dv):
    """Crossing of the line p + lam * d with edge k: (crosses, lam, sign of the move relative to
    the edge: +1 leftwards). Half-open in the side of the end points, so that a line through a
    vertex crosses exactly one of two edges meeting there."""
    au, av, bu, bv = seg[k, 0], seg[k, 1], seg[k, 2], seg[k, 3]
    sa = du * (av - pv) - dv * (au - pu)
    sb = du * (bv - pv) - dv * (bu - pu)
    if (sa > 0) == (sb > 0):
        return False, 0.0, 0
    eu, ev = bu - au, bv - av
    den = du * ev - dv * eu  # cross(d, b - a)
    if den == 0.0:
        return False, 0.0, 0
    lam = ((au - pu) * ev - (av - pv) * eu) / den
    return True, lam, (1 if den < 0 else -1)  # cross(b - a, d) = -den


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _coverage(sil, v, pu, pv):
    """Coverage at point p of view v of the silhouettes `sil` (see covered)."""
    seg, weight, cell_start, items, corner, origin, cell = sil
    G = GRID
    c = cell[v]
    fi = (pu - origin[v, 0]) / c
    fj = (pv - origin[v, 1]) / c
    if not (fi >= 0.0 and fj >= 0.0 and fi < G and fj < G):
        return 0
    i = int(fi)
    j = int(fj)
    cu = origin[v, 0] + i * c
    cv = origin[v, 1] + j * c
    n = corner[v, j, i]
    du, dv = pu - cu, pv - cv
    ci = j * G + i
    for t in range(cell_start[v, ci], cell_start[v, ci + 1]):
        k = items[t]
        ok, lam, s = _crossing(seg, k, cu, cv, du, dv)
        if ok and 0.0 <= lam < 1.0:
            n += s * weight[k]
    return n


@njit(cache=True, nogil=True, error_model="numpy")
def covered(view, uv, sil):
    """(M,) bool: is view-image point uv[m] of chunk view view[m] covered by the body? `sil` holds
    a chunk of views: (seg, weight, cell_start, items, corner, origin, cell), the views' edges
    concatenated in seg / weight, cell_start (V, G*G+1) holds absolute indices
    into items and items absolute rows of seg; corner (V, G+1, G+1), origin (V, 2), cell (V,)."""
    out = np.empty(len(view), np.bool_)
    for m in range(len(view)):
        out[m] = _coverage(sil, view[m], uv[m, 0], uv[m, 1]) > 0
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def _first_change(sil, v, pu, pv, du, dv, length, buf_l, buf_d):
    """Distance along unit (du, dv) from p at which coverage first changes; inf if not before `length`."""
    seg, weight, cell_start, items, corner, origin, cell = sil
    G = GRID
    o0, o1, c = origin[v, 0], origin[v, 1], cell[v]
    n = _coverage(sil, v, pu, pv)
    start = n > 0
    # clip [0, length] to the grid box
    t0, t1 = 0.0, length
    size = G * c
    for ax in range(2):
        pa = pu if ax == 0 else pv
        da = du if ax == 0 else dv
        lo = o0 if ax == 0 else o1
        if da == 0.0:
            if pa < lo or pa > lo + size:
                return np.inf
        else:
            ta, tb = (lo - pa) / da, (lo + size - pa) / da
            if ta > tb:
                ta, tb = tb, ta
            t0, t1 = max(t0, ta), min(t1, tb)
    if not t0 < t1:
        return np.inf
    i = min(max(int(np.floor((pu + t0 * du - o0) / c)), 0), G - 1)
    j = min(max(int(np.floor((pv + t0 * dv - o1) / c)), 0), G - 1)
    # incremental cell walk: where the line leaves the current cell along u and along v
    step_i = 1 if du > 0 else -1
    step_j = 1 if dv > 0 else -1
    tu = (o0 + (i + (1 if du > 0 else 0)) * c - pu) / du if du != 0.0 else np.inf
    tv = (o1 + (j + (1 if dv > 0 else 0)) * c - pv) / dv if dv != 0.0 else np.inf
    dtu = c / abs(du) if du != 0.0 else np.inf
    dtv = c / abs(dv) if dv != 0.0 else np.inf
    lam_in = t0
    while True:
        lam_out = min(tu, tv, t1)
        ci = j * G + i
        nb = 0
        for t in range(cell_start[v, ci], cell_start[v, ci + 1]):
            k = items[t]
            ok, lam, s = _crossing(seg, k, pu, pv, du, dv)
            if ok and lam >= lam_in and lam < lam_out:
                q = nb  # insertion into the sorted buffer
                while q > 0 and buf_l[q - 1] > lam:
                    buf_l[q] = buf_l[q - 1]
                    buf_d[q] = buf_d[q - 1]
                    q -= 1
                buf_l[q] = lam
                buf_d[q] = s * weight[k]
                nb += 1
        for q in range(nb):
            n += buf_d[q]
            if (n > 0) != start:
                return buf_l[q]
        if lam_out >= t1:
            return np.inf
        if tu <= tv:
            i += step_i
            tu += dtu
        else:
            j += step_j
            tv += dtv
        if i < 0 or j < 0 or i >= G or j >= G:
            return np.inf
        lam_in = lam_out


@njit(cache=True, nogil=True, error_model="numpy")
def _crossing_buffers(sil):
    """Buffers for the crossings of a line with one cell's edges: as many as the fullest cell holds."""
    cell_start = sil[2]
    most = 1
    for v in range(cell_start.shape[0]):
        for c in range(cell_start.shape[1] - 1):
            most = max(most, cell_start[v, c + 1] - cell_start[v, c])
    return np.empty(most), np.empty(most, np.int64)


@njit(cache=True, nogil=True, error_model="numpy")
def first_change(view, p, d, length, sil):
    """(M,) distance lam in [0, length[m]) along the unit direction d[m] from p[m] at which
    "covered" first differs from its value at p[m]; inf if it does not before length[m] or the
    line leaves the view's grid (beyond it nothing is covered)."""
    out = np.empty(len(view))
    buf_l, buf_d = _crossing_buffers(sil)
    for m in range(len(view)):
        out[m] = _first_change(sil, view[m], p[m, 0], p[m, 1],
                               d[m, 0], d[m, 1], length[m], buf_l, buf_d)
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def refine_candidates(view, q, tan, chord_half, bracket, accept_eps, min_chord, sil):
    """Contour test and normal of candidate points q (M, 2) with unit image tangents tan (M, 2):
    exactly one side 0.5 px along the edge normal n0 covered; the contour crossings 2*bracket px
    long across it, chord_half px to either side along the tangent, one each with the outside on
    the same side; their chord longer than min_chord; along its normal n covered at
    q - e n and not at q + e n for every e in accept_eps. Returns ok (M,) and n (M, 2) (outward)."""
    M = len(view)
    ok = np.zeros(M, np.bool_)
    n_out = np.zeros((M, 2))
    buf_l, buf_d = _crossing_buffers(sil)
    for m in range(M):
        v = view[m]
        qu, qv = q[m, 0], q[m, 1]
        tu, tv = tan[m, 0], tan[m, 1]
        nu, nv = -tv, tu
        e = accept_eps[len(accept_eps) - 1]
        if (_coverage(sil, v, qu - e * nu, qv - e * nv) > 0) == (_coverage(sil, v, qu + e * nu, qv + e * nv) > 0):
            continue
        good = True
        o_first = 0
        end_u = np.zeros(2)
        end_v = np.zeros(2)
        for side in range(2):
            sg = 1.0 if side == 0 else -1.0
            lu = qu + sg * chord_half * tu - bracket * nu
            lv = qv + sg * chord_half * tv - bracket * nv
            h_lo = _coverage(sil, v, lu, lv) > 0
            h_hi = _coverage(sil, v, lu + 2.0 * bracket * nu, lv + 2.0 * bracket * nv) > 0
            o = 1 if h_lo else -1  # +1: the outside is along +n0
            if h_lo == h_hi or (side == 1 and o != o_first):
                good = False
                break
            o_first = o
            lam = _first_change(sil, v, lu, lv, nu, nv, 2.0 * bracket, buf_l, buf_d)
            if not np.isfinite(lam):
                good = False
                break
            end_u[side] = lu + lam * nu
            end_v[side] = lv + lam * nv
        if not good:
            continue
        cu, cv = end_u[0] - end_u[1], end_v[0] - end_v[1]
        length = np.sqrt(cu * cu + cv * cv)
        if not length > min_chord:
            continue
        au, av = -cv / length, cu / length
        if (au * nu + av * nv) * o_first < 0:
            au, av = -au, -av
        for r in range(len(accept_eps)):
            e = accept_eps[r]
            if not (_coverage(sil, v, qu - e * au, qv - e * av) > 0) or _coverage(sil, v, qu + e * au, qv + e * av) > 0:
                good = False
                break
        if good:
            ok[m] = True
            n_out[m, 0], n_out[m, 1] = au, av
    return ok, n_out
