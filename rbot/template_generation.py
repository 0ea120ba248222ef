"""Computing the sparse viewpoint model from the mesh's projected silhouette, exactly.

Each view's silhouette is computed as 2-D geometry (rbot._template_kernels): the projected edges
across which the triangle coverage changes, in a grid, with the coverage at the grid corners. On
it: candidates are sampled on silhouette edges, the local contour direction is the chord between
the contour crossings 3 px to either side, and a point is kept only if the view image is covered
0.25 px and 0.5 px inside the contour and not as far outside (px of an `image_size`-wide view);
foreground / background distances are the first change of coverage along the normal. Nothing of
the contour model is ray cast, so embree stays an independent check of it (tests/test_templates.py).
The depth modality's surface points are ray cast (embree): a grid of rays from each view camera
over the body's bounding sphere, the first hits with their outward face normals, a seeded subset.
"""
from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .errors import InputError
from .templates import TemplateConfig, Templates
from .viewsphere import look_at_rotations, view_directions

# Geometry of the contour probes, in pixels of the image_size-wide view.
_CHORD_HALF = 3.0        # chord ends +-3 px along the tangent (the reference's 7-px window)
_BRACKET = 3.0           # contour crossing searched +-3 px along the first normal estimate
_ACCEPT_EPS = (0.25, 0.5)
_MIN_CHORD = 3.0
_MAX_ROUNDS = 12
_VIEWS_PER_CHUNK = 128
_THREADS = 2  # the kernels release the GIL; 2 threads on 2 cores: 4.8 -> ~3 s for the shampoo bottle
_PARALLEL_MIN = 4096  # queries; smaller batches are not worth a thread hand-off
_SURFACE_GRID = 32  # rays per side of each view's grid for the surface points (1024 rays a view)


class _MeshEdges:
    """The mesh's unique edges and, for every face edge (v0v1, v1v2, v2v0), its unique edge and
    whether the face runs along it (+1) or against it (-1)."""

    def __init__(self, mesh):
        self.V = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
        self.F = np.ascontiguousarray(mesh.faces, dtype=np.int64)
        self.edges = np.ascontiguousarray(mesh.edges_unique, dtype=np.int64)
        self.face_edge = np.ascontiguousarray(np.asarray(mesh.edges_unique_inverse, dtype=np.int64).reshape(-1, 3))
        # face edge k of face f starts at vertex F[f, k]: +1 where the unique edge starts there too
        self.face_orient = np.where(self.edges[self.face_edge][..., 0] == self.F, 1, -1).astype(np.int64)


class _Silhouettes:
    """The silhouettes of a chunk of views (local index 0..K-1), answering coverage queries. The
    kernels release the GIL: with a thread pool, views and big query batches are split over it."""

    def __init__(self, edges: _MeshEdges, R_bc, centres, focal, half_image, pool=None, n_threads: int = 1):
        from . import _template_kernels as kernels  # numba: imported when templates are made, not by `import rbot`

        self.kernels = kernels
        self.pool = pool
        self.n_threads = n_threads

        def one(k):
            return kernels.view_silhouette(edges.V, edges.F, edges.face_edge, edges.face_orient, edges.edges,
                                           np.ascontiguousarray(R_bc[k]), np.ascontiguousarray(centres[k]),
                                           focal, half_image)

        parts = list(map(one, range(len(R_bc))) if pool is None else pool.map(one, range(len(R_bc))))
        self.ends = [p[0] for p in parts]
        self.segments = [p[1] for p in parts]
        seg_off = np.cumsum([0] + [len(p[1]) for p in parts])
        item_off = np.cumsum([0] + [len(p[6]) for p in parts])
        seg = np.concatenate([p[1] for p in parts]).reshape(-1, 4)
        weight = np.concatenate([p[2] for p in parts])
        origin = np.stack([p[3] for p in parts])
        cell = np.array([p[4] for p in parts])
        cell_start = np.stack([p[5] + item_off[k] for k, p in enumerate(parts)])
        items = np.concatenate([p[6] + seg_off[k] for k, p in enumerate(parts)])
        corner = np.stack([p[7] for p in parts])
        #: the chunk as the kernels take it (see kernels.covered)
        self.sil = (seg, weight, cell_start, items, corner, origin, cell)

    def _split(self, fn, arrays, *rest):
        """fn(*arrays, *rest) with the per-query arrays cut into one contiguous part per thread."""
        arrays = [np.ascontiguousarray(a) for a in arrays]
        n = len(arrays[0])
        if self.pool is None or n < _PARALLEL_MIN:
            return fn(*arrays, *rest)
        cuts = np.linspace(0, n, self.n_threads + 1).astype(int)
        futures = [self.pool.submit(fn, *(a[i:j] for a in arrays), *rest) for i, j in zip(cuts[:-1], cuts[1:])]
        out = [f.result() for f in futures]
        if isinstance(out[0], tuple):
            return tuple(np.concatenate(parts) for parts in zip(*out))
        return np.concatenate(out)

    def refine(self, view, q, tan):
        """Contour test and normal of candidates q (M, 2) with unit tangents tan (M, 2): see
        kernels.refine_candidates. Returns (accepted mask, unit outward normals (M, 2))."""
        return self._split(self.kernels.refine_candidates, (view, q, tan), _CHORD_HALF, _BRACKET,
                           np.array(_ACCEPT_EPS), _MIN_CHORD, self.sil)

    def first_change(self, view, p, d, length) -> np.ndarray:
        """(M,) distance along unit d from p where coverage first changes; inf if not before length."""
        length = np.broadcast_to(np.asarray(length, dtype=np.float64), (len(view),))
        return self._split(self.kernels.first_change, (view, p, d, length), self.sil)


def _silhouette_candidates(V, ends, seg, R_bc, centre, focal, rng, m):
    """Sample m points on the silhouette edges of one view, by projected length: camera-frame
    points, image points, image tangents (unit), or None without silhouette edges."""
    if len(ends) == 0:
        return None
    cum = np.cumsum(np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]))
    if not cum[-1] > 0:
        return None
    u = rng.random((2, m))
    idx = np.minimum(np.searchsorted(cum, u[0] * cum[-1], side="right"), len(cum) - 1)
    t = u[1][:, None]
    Xa = (V[ends[idx, 0]] - centre) @ R_bc
    Xb = (V[ends[idx, 1]] - centre) @ R_bc
    dX = Xb - Xa
    X = Xa + t * dX
    z = X[:, 2:3]
    q = focal * X[:, :2] / z
    tan = focal * (dX[:, :2] * z - X[:, :2] * dX[:, 2:3]) / (z * z)
    tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-300)
    return X, q, tan


def _exit_distance(p, d, half):
    """(M,) distance along unit d from p (inside the square [-half, half]^2) to its border."""
    with np.errstate(divide="ignore"):
        t = np.where(d > 0, (half - p) / d, np.where(d < 0, (-half - p) / d, np.inf))
    return np.maximum(t.min(axis=1), 0.0)


def generate_templates(body, config: TemplateConfig | None = None, progress: bool = False) -> Templates:
    """Compute the sparse viewpoint model of `body` (see the module docstring)."""
    config = TemplateConfig() if config is None else config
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
    edges = _MeshEdges(mesh)
    V = edges.V
    dirs = view_directions(config.n_divides)
    nv = len(dirs)
    R_bc = look_at_rotations(dirs)
    centres = dirs * r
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
    n_threads = min(_THREADS, os.cpu_count() or 1)
    pool = ThreadPoolExecutor(n_threads) if n_threads > 1 else None
    try:
        first_rate = 0.7  # expected share of candidates accepted; then the previous chunk's first round's
        for chunk in chunks:
            sil = _Silhouettes(edges, R_bc[chunk], centres[chunk], focal, half_image, pool, n_threads)
            local = range(len(chunk))
            rngs = [np.random.default_rng([config.seed, int(i)]) for i in chunk]
            accepted = [[] for _ in local]  # per local view: lists of (X_cam, q, n) arrays
            n_acc = np.zeros(len(chunk), dtype=np.int64)
            rate = np.full(len(chunk), first_rate)
            for _round in range(_MAX_ROUNDS):
                need = np.flatnonzero(n_acc < n_pts)
                if not len(need):
                    break
                views, Xs, qs, tans = [], [], [], []
                for k in need:
                    m = int(np.ceil(1.2 * (n_pts - n_acc[k]) / max(rate[k], 0.02))) + 8
                    m = min(m, 50 * n_pts)
                    i = int(chunk[k])
                    cand = _silhouette_candidates(V, sil.ends[k], sil.segments[k], R_bc[i], centres[i], focal,
                                                  rngs[k], m)
                    if cand is None:
                        raise InputError(f"template view {i} of body {body.name} shows no contour; "
                                         "is the mesh degenerate (flat or empty)?")
                    views.append(np.full(len(cand[1]), k, dtype=np.int64))
                    Xs.append(cand[0])
                    qs.append(cand[1])
                    tans.append(cand[2])
                view = np.concatenate(views)
                X = np.concatenate(Xs)
                q = np.concatenate(qs)
                ok, n2 = sil.refine(view, q, np.concatenate(tans))
                bounds = np.cumsum([0] + [len(a) for a in views])
                if _round == 0:
                    first_rate = float(np.clip(ok.mean(), 0.02, 0.95))
                for c, k in enumerate(need):
                    sel = bounds[c] + np.flatnonzero(ok[bounds[c]:bounds[c + 1]])
                    rate[k] = max(0.5 * rate[k] + 0.5 * len(sel) / (bounds[c + 1] - bounds[c]), 1e-3)
                    take = sel[: n_pts - n_acc[k]]
                    accepted[k].append((X[take], q[take], n2[take]))
                    n_acc[k] += len(take)
            short = np.flatnonzero(n_acc < n_pts)
            if len(short):
                raise InputError(f"could not find {n_pts} contour points in template views {chunk[short[:5]].tolist()} "
                                 f"of body {body.name} ({n_acc[short[:5]].tolist()} found); try fewer n_points")
            view = np.repeat(np.arange(len(chunk), dtype=np.int64), n_pts)
            X, q, n2 = (np.concatenate([a[j] for acc in accepted for a in acc]) for j in range(3))
            eps = _ACCEPT_EPS[-1]
            # foreground: from just inside along -n until the coverage ends (inf: never, see below)
            fg = eps + sil.first_change(view, q - eps * n2, -n2, 4.0 * S)
            # background: from just outside along +n until covered again; inf if the line leaves the view image first
            start_bg = q + eps * n2
            bg = eps + sil.first_change(view, start_bg, n2, _exit_distance(start_bg, n2, half_image))
            z = X[:, 2]
            scale = z / focal  # px -> metres in the plane of the point
            Rb = R_bc[chunk[view]]
            P_body = np.einsum("nij,nj->ni", Rb, X) + centres[chunk[view]]
            n_cam = np.column_stack([n2, np.zeros(len(n2))])
            n_body = np.einsum("nij,nj->ni", Rb, n_cam)
            sl = slice(int(chunk[0]), int(chunk[-1]) + 1)
            centers[sl] = P_body.reshape(len(chunk), n_pts, 3)
            normals[sl] = n_body.reshape(len(chunk), n_pts, 3)
            d_fg[sl] = np.where(np.isfinite(fg), fg * scale, 2.0 * D).reshape(len(chunk), n_pts)
            d_bg[sl] = (bg * scale).reshape(len(chunk), n_pts)
            if bar is not None:
                bar.update(len(chunk))
    finally:
        if pool is not None:
            pool.shutdown()
    if bar is not None:
        bar.close()
    points, point_normals = surface_points(mesh, dirs, r, D, config.n_surface_points, config.seed)
    return Templates(config=config, mesh_hash=body.mesh_hash, unit_in_metres=body.unit_in_metres,
                     diameter=D, body_name=body.name, orientations=-dirs, centers=centers, normals=normals,
                     fg_distances=d_fg, bg_distances=d_bg, surface_points=points, surface_normals=point_normals,
                     generation_seconds=time.perf_counter() - start_time)


def surface_points(mesh, dirs: np.ndarray, radius: float, diameter: float, n: int, seed: int = 0):
    """((V, n, 3), (V, n, 3)) float32: per view direction p (camera at radius * p looking at the
    origin), n points on the surface it sees and their outward normals, body frame. A grid of
    _SURFACE_GRID^2 rays over the body's bounding sphere (radius = diameter / 2: the diameter is
    the sphere about the origin) is cast with embree; of the first hits, n are drawn without
    replacement (with replacement when fewer were hit), seeded per view."""
    nv = len(dirs)
    out_p = np.zeros((nv, n, 3), np.float32)
    out_n = np.zeros((nv, n, 3), np.float32)
    if n == 0:
        return out_p, out_n
    G = _SURFACE_GRID
    half = np.tan(np.arcsin(min(0.5 * diameter / radius, 0.999)))  # the sphere's half-width on the image plane
    g = np.linspace(-half, half, G)
    gx, gy = np.meshgrid(g, g)
    rays_cam = np.column_stack([gx.ravel(), gy.ravel(), np.ones(G * G)])
    rays_cam /= np.linalg.norm(rays_cam, axis=1, keepdims=True)
    R_bc = look_at_rotations(dirs)
    origins = np.repeat(dirs * radius, G * G, axis=0)
    rays = np.einsum("vij,nj->vni", R_bc, rays_cam).reshape(-1, 3)
    tri_all = mesh.ray.intersects_first(origins, rays)
    ray_idx = np.flatnonzero(tri_all >= 0)
    tri = tri_all[ray_idx]
    view_of = ray_idx // (G * G)
    face_n = mesh.face_normals[tri]
    # the hit: the ray against its triangle's plane (float64; embree's own hit is float32)
    o, d = origins[ray_idx], rays[ray_idx]
    s_hit = np.einsum("ij,ij->i", mesh.vertices[mesh.faces[tri, 0]] - o, face_n) / np.einsum("ij,ij->i", d, face_n)
    loc = o + s_hit[:, None] * d
    finite = np.isfinite(loc).all(axis=1) & np.isfinite(face_n).all(axis=1)  # a degenerate face: no point
    view_of, loc, face_n = view_of[finite], loc[finite], face_n[finite]
    face_n = np.where((np.einsum("ij,ij->i", face_n, rays[ray_idx]) > 0)[:, None], -face_n, face_n)
    order = np.argsort(view_of, kind="stable")
    view_of, loc, face_n = view_of[order], loc[order], face_n[order]
    starts = np.searchsorted(view_of, np.arange(nv + 1))
    for v in range(nv):
        a, b = starts[v], starts[v + 1]
        if b == a:
            raise InputError(f"template view {v} sees no surface of the body; is the mesh degenerate?")
        rng = np.random.default_rng([seed, v, 1])
        pick = a + rng.choice(b - a, n, replace=(b - a) < n)
        out_p[v] = loc[pick]
        out_n[v] = face_n[pick]
    return out_p, out_n
