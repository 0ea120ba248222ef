"""Computing the sparse viewpoint model by ray casting (embree through trimesh), never by rendering.

Candidates are sampled on silhouette edges of the mesh, the local contour direction is measured by
bisection on two rays 3 px to either side, and a point is kept only if a ray 0.25 px and 0.5 px
inside the contour hits the body and the rays as far outside miss it (px of an `image_size`-wide
view); foreground / background distances come from marching along the normal with growing steps,
then bisection.
"""
from __future__ import annotations

import time

import numpy as np

from .errors import InputError
from .templates import GENERATOR_REVISION, TemplateConfig, Templates  # noqa: F401
from .viewsphere import look_at_rotation, view_directions

# Geometry of the contour probes, in pixels of the image_size-wide view.
_CHORD_HALF = 3.0        # chord ends +-3 px along the tangent (the reference's 7-px window)
_BRACKET = 3.0           # bisection bracket +-3 px along the first normal estimate
_BISECT_CHORD = 6        # -> 6 px / 2^6 = 0.09 px per chord end, ~0.9 deg on the normal (5 steps measurably worsened tracking)
_ACCEPT_EPS = (0.25, 0.5)
_MIN_CHORD = 3.0
_MARCH_STEPS_PER_DIAMETER = 96   # first step of the distance march; steps then grow (see _march)
_MARCH_GROWTH = 1.0 / 10.0
_BISECT_DIST = 5
_MAX_ROUNDS = 12
_VIEWS_PER_CHUNK = 128



class _ViewRays:
    """Casts rays from the view cameras through view-image points (px, principal point 0)."""

    _PARALLEL_MIN = 8192  # embree releases the GIL: big batches are split over threads

    def __init__(self, mesh, R_bc: np.ndarray, centres: np.ndarray, focal: float, pool=None):
        self.intersector = mesh.ray
        self.pool = pool
        self.n_threads = pool._max_workers if pool is not None else 1
        self.R_bc = R_bc
        self.centres = centres
        self.focal = focal
        self.n_rays = 0

    def _cast(self, view: np.ndarray, uv: np.ndarray) -> np.ndarray:
        d_cam = np.empty((len(view), 3))
        d_cam[:, :2] = uv / self.focal
        d_cam[:, 2] = 1.0
        d = np.einsum("nij,nj->ni", self.R_bc[view], d_cam)
        d /= np.sqrt((d * d).sum(axis=1))[:, None]
        return self.intersector.intersects_first(self.centres[view], d) >= 0

    def hits(self, view: np.ndarray, uv: np.ndarray) -> np.ndarray:
        """(M,) view indices and (M, 2) view-image points -> (M,) bool, True where the ray hits."""
        if len(view) == 0:
            return np.zeros(0, dtype=bool)
        self.n_rays += len(view)
        if self.pool is None or len(view) < self._PARALLEL_MIN:
            return self._cast(view, uv)
        parts = np.array_split(np.arange(len(view)), self.n_threads)
        return np.concatenate(list(self.pool.map(lambda i: self._cast(view[i], uv[i]), parts)))


def _silhouette_candidates(mesh_data, facing, R_bc, centre, focal, rng, m):
    """Sample m points on the silhouette edges of one view (`facing`: (F,) front-facing faces):
    camera-frame points, image points, image tangents (unit), or None without silhouette edges."""
    V, N, off, adj, adj_e, boundary = mesh_data
    sil = facing[adj[:, 0]] != facing[adj[:, 1]]
    E = np.concatenate([adj_e[sil], boundary], axis=0)
    if len(E) == 0:
        return None
    Xa = (V[E[:, 0]] - centre) @ R_bc
    Xb = (V[E[:, 1]] - centre) @ R_bc
    ua = focal * Xa[:, :2] / Xa[:, 2:3]
    ub = focal * Xb[:, :2] / Xb[:, 2:3]
    w = np.linalg.norm(ub - ua, axis=1)
    total = w.sum()
    if not total > 0:
        return None
    idx = rng.choice(len(E), size=m, p=w / total)
    t = rng.random(m)[:, None]
    X = Xa[idx] + t * (Xb[idx] - Xa[idx])
    dX = Xb[idx] - Xa[idx]
    z = X[:, 2:3]
    q = focal * X[:, :2] / z
    tan = focal * (dX[:, :2] * z - X[:, :2] * dX[:, 2:3]) / (z * z)
    tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-300)
    return X, q, tan


def _projected_boxes(V, R_bc, centres, focal, half_image, margin=1.0):
    """(K, 4) image boxes (u_min, v_min, u_max, v_max) of the mesh vertices seen from K views,
    grown by `margin` px and clipped to the view image."""
    out = np.empty((len(R_bc), 4))
    for k in range(len(R_bc)):
        X = (V - centres[k]) @ R_bc[k]
        uv = focal * X[:, :2] / X[:, 2:3]
        out[k, :2] = np.maximum(uv.min(axis=0) - margin, -half_image)
        out[k, 2:] = np.minimum(uv.max(axis=0) + margin, half_image)
    return out


def _bisect(rays, view, base, direction, lam_in, lam_out, iters):
    """Boundary between a hitting point base+lam_in*dir and a missing one base+lam_out*dir."""
    for _ in range(iters):
        mid = 0.5 * (lam_in + lam_out)
        h = rays.hits(view, base + mid[:, None] * direction)
        lam_in = np.where(h, mid, lam_in)
        lam_out = np.where(h, lam_out, mid)
    return 0.5 * (lam_in + lam_out)


def _refine_candidates(rays, view, q, tan):
    """Contour normal from a 6-px chord measured by bisection; acceptance by inside/outside rays.
    Returns (accepted mask, unit outward normals (M, 2))."""
    n0 = np.column_stack([-tan[:, 1], tan[:, 0]])
    ends = []
    orient = []
    # cheap first filter with the edge normal: exactly one side of the point may hit
    # (drops occluded and interior silhouette edges before the chord bisection)
    eps = _ACCEPT_EPS[-1]
    ok = rays.hits(view, q - eps * n0) != rays.hits(view, q + eps * n0)
    for sgn in (1.0, -1.0):
        base = q + sgn * _CHORD_HALF * tan
        o = np.zeros(len(q))  # +1: the outside is along +n0
        lam = np.zeros(len(q))
        sel = np.flatnonzero(ok)
        h_lo = rays.hits(view[sel], base[sel] - _BRACKET * n0[sel])
        h_hi = rays.hits(view[sel], base[sel] + _BRACKET * n0[sel])
        ok[sel] &= h_lo != h_hi
        o[sel] = np.where(h_lo, 1.0, -1.0)
        sel = np.flatnonzero(ok)
        lam[sel] = _bisect(rays, view[sel], base[sel], n0[sel], -o[sel] * _BRACKET, o[sel] * _BRACKET,
                           _BISECT_CHORD)
        orient.append(o)
        ends.append(base + lam[:, None] * n0)
    ok &= orient[0] == orient[1]
    chord = ends[0] - ends[1]
    length = np.linalg.norm(chord, axis=1)
    ok &= length > _MIN_CHORD
    n = np.column_stack([-chord[:, 1], chord[:, 0]]) / np.maximum(length, 1e-12)[:, None]
    flip = (n * n0).sum(axis=1) * orient[0] < 0
    n[flip] *= -1.0
    for eps in _ACCEPT_EPS:
        sel = np.flatnonzero(ok)
        inside = rays.hits(view[sel], q[sel] - eps * n[sel])
        outside = rays.hits(view[sel], q[sel] + eps * n[sel])
        ok[sel] &= inside & ~outside
    return ok, n


def _march(rays, view, q, n, sign, step, start, limit_px, box):
    """Distance (px) from q along sign*n to the first hit/miss change; inf if limit_px is reached
    or the point leaves `box` ((M, 4): u_min, v_min, u_max, v_max per point) first: the box of the
    view's projected vertices (nothing can be hit outside it) clipped to the view image."""
    m = len(q)
    direction = sign * n
    first = rays.hits(view, q + start * direction)  # inside for sign -1, outside for +1
    dist = np.full(m, np.inf)
    active = np.arange(m)
    lam_prev = np.full(m, start)
    k = 1
    while len(active):
        lam = start + step * k * (1.0 + _MARCH_GROWTH * k)  # growing steps: fine near the contour
        pts = q[active] + lam * direction[active]
        b = box[active]
        out_of_image = ((pts[:, 0] < b[:, 0]) | (pts[:, 1] < b[:, 1]) | (pts[:, 0] > b[:, 2])
                        | (pts[:, 1] > b[:, 3]))
        if lam > limit_px:
            out_of_image[:] = True
        h = rays.hits(view[active], pts)
        changed = (h != first[active]) & ~out_of_image
        done = changed | out_of_image
        idx = active[changed]
        if len(idx):
            lam_in = lam_prev[idx]
            lam_out = np.full(len(idx), lam)
            # bisection keeps lam_in on the `first` side
            for _ in range(_BISECT_DIST):
                mid = 0.5 * (lam_in + lam_out)
                hm = rays.hits(view[idx], q[idx] + mid[:, None] * direction[idx])
                same = hm == first[idx]
                lam_in = np.where(same, mid, lam_in)
                lam_out = np.where(same, lam_out, mid)
            dist[idx] = 0.5 * (lam_in + lam_out)
        lam_prev[active] = lam
        active = active[~done]
        k += 1
    return dist


def generate_templates(body, config: TemplateConfig = TemplateConfig(), progress: bool = False) -> Templates:
    """Compute the sparse viewpoint model of `body` (see the module docstring)."""
    start_time = time.perf_counter()
    mesh = body.merged_mesh()
    D = body.diameter
    r = config.sphere_radius
    if r <= 0.6 * D:
        raise InputError(f"sphere_radius {r} m is too small for a body {D:.3f} m across: the view cameras "
                         f"would be inside or too close to it; use at least {1.2 * D:.2f} m")
    S = config.image_size
    focal = (S - 20) * r / D
    half_image = S / 2.0
    from trimesh.grouping import group_rows

    V = np.asarray(mesh.vertices, dtype=np.float64)
    F = np.asarray(mesh.faces)
    N = np.asarray(mesh.face_normals, dtype=np.float64)
    off = (N * V[F[:, 0]]).sum(axis=1)
    es = mesh.edges_sorted
    boundary = es[group_rows(es, require_count=1)]
    mesh_data = (V, N, off, np.asarray(mesh.face_adjacency), np.asarray(mesh.face_adjacency_edges), boundary)

    dirs = view_directions(config.n_divides)
    nv = len(dirs)
    R_bc = np.stack([look_at_rotation(p) for p in dirs])
    centres = dirs * r
    import os
    from concurrent.futures import ThreadPoolExecutor

    n_threads = max(1, min(4, os.cpu_count() or 1))
    pool = ThreadPoolExecutor(n_threads) if n_threads > 1 else None
    rays = _ViewRays(mesh, R_bc, centres, focal, pool)
    n_pts = config.n_points
    centers = np.zeros((nv, n_pts, 3), np.float32)
    normals = np.zeros((nv, n_pts, 3), np.float32)
    d_fg = np.zeros((nv, n_pts), np.float32)
    d_bg = np.zeros((nv, n_pts), np.float32)

    chunks = [np.arange(i, min(i + _VIEWS_PER_CHUNK, nv)) for i in range(0, nv, _VIEWS_PER_CHUNK)]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=nv, desc=f"templates {body.name}", unit="view")
    step = (S - 20) / _MARCH_STEPS_PER_DIAMETER
    for chunk in chunks:
        rngs = {int(i): np.random.default_rng([config.seed, int(i)]) for i in chunk}
        accepted = {int(i): [] for i in chunk}  # lists of (X_cam, q, n) arrays
        n_acc = {int(i): 0 for i in chunk}
        rate = {int(i): 0.7 for i in chunk}
        for _round in range(_MAX_ROUNDS):
            need = [i for i in accepted if n_acc[i] < n_pts]
            if not need:
                break
            views, Xs, qs, tans = [], [], [], []
            facing_all = (N @ centres[need].T - off[:, None]) > 0.0  # (F, len(need))
            for col, i in enumerate(need):
                m = int(np.ceil(1.1 * (n_pts - n_acc[i]) / max(rate[i], 0.02))) + 8
                m = min(m, 50 * n_pts)
                cand = _silhouette_candidates(mesh_data, facing_all[:, col], R_bc[i], centres[i], focal,
                                              rngs[i], m)
                if cand is None:
                    raise InputError(f"template view {i} of body {body.name} shows no contour; "
                                     "is the mesh degenerate (flat or empty)?")
                X, q, tan = cand
                views.append(np.full(len(q), i))
                Xs.append(X)
                qs.append(q)
                tans.append(tan)
            view = np.concatenate(views)
            X = np.concatenate(Xs)
            q = np.concatenate(qs)
            tan = np.concatenate(tans)
            ok, n2 = _refine_candidates(rays, view, q, tan)
            for i in need:
                sel = np.flatnonzero((view == i) & ok)
                tried = int((view == i).sum())
                rate[i] = max(0.5 * rate[i] + 0.5 * len(sel) / tried, 1e-3)
                take = sel[: n_pts - n_acc[i]]
                accepted[i].append((X[take], q[take], n2[take]))
                n_acc[i] += len(take)
        short = [i for i in accepted if n_acc[i] < n_pts]
        if short:
            raise InputError(f"could not find {n_pts} contour points in template views {short[:5]} of body "
                             f"{body.name} ({[n_acc[i] for i in short[:5]]} found); try fewer n_points")
        view = np.repeat(chunk, n_pts)
        X = np.concatenate([np.concatenate([a[0] for a in accepted[int(i)]]) for i in chunk])
        q = np.concatenate([np.concatenate([a[1] for a in accepted[int(i)]]) for i in chunk])
        n2 = np.concatenate([np.concatenate([a[2] for a in accepted[int(i)]]) for i in chunk])
        no_box = np.tile([-np.inf, -np.inf, np.inf, np.inf], (len(view), 1))
        fg = _march(rays, view, q, n2, -1.0, step, _ACCEPT_EPS[-1], 2.0 * S, no_box)
        box = _projected_boxes(V, R_bc[chunk], centres[chunk], focal, half_image)
        bg = _march(rays, view, q, n2, +1.0, step, _ACCEPT_EPS[-1], 2.0 * S, box[view - chunk[0]])
        z = X[:, 2]
        scale = z / focal  # px -> metres in the plane of the point
        Rb = R_bc[view]
        P_body = np.einsum("nij,nj->ni", Rb, X) + centres[view]
        n_cam = np.column_stack([n2, np.zeros(len(n2))])
        n_body = np.einsum("nij,nj->ni", Rb, n_cam)
        sl = slice(int(chunk[0]), int(chunk[-1]) + 1)
        centers[sl] = P_body.reshape(len(chunk), n_pts, 3)
        normals[sl] = n_body.reshape(len(chunk), n_pts, 3)
        d_fg[sl] = np.where(np.isfinite(fg), fg * scale, 2.0 * D).reshape(len(chunk), n_pts)
        d_bg[sl] = (bg * scale).reshape(len(chunk), n_pts)
        if bar is not None:
            bar.update(len(chunk))
    if bar is not None:
        bar.close()
    if pool is not None:
        pool.shutdown()
    return Templates(config=config, mesh_hash=body.mesh_hash, unit_in_metres=body.unit_in_metres,
                     diameter=D, body_name=body.name, orientations=-dirs, centers=centers, normals=normals,
                     fg_distances=d_fg, bg_distances=d_bg,
                     generation_seconds=time.perf_counter() - start_time)
