"""Occlusion between bodies from a coarse depth image of the other bodies, made once per frame.

The depth image holds, for cells of step x step pixels, the camera-frame depth z (metres) of the
nearest surface of the other bodies at the cell centre (inf where there is none); a backend
rasterises it (`Backend.rasterise_depth`: z-buffered triangles, perspective-correct depth). Cell
(i, j) is centred on pixel (j * step + (step - 1) / 2, i * step + (step - 1) / 2) and holds the
pixels u in [j * step - 1/2, (j + 1) * step - 1/2).
"""
from __future__ import annotations

import numpy as np

#: Offsets (px) of the points tested around a line centre, in units of the dilation radius:
#: the centre and a 4-point cross.
CROSS = np.array([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


def grid_shape(intrinsics, step: int) -> tuple:
    """(h, w) cells of a depth image of the intrinsics' image at `step` px per cell."""
    return (-(-intrinsics.height // step), -(-intrinsics.width // step))


class OcclusionMap:
    """The occlusion test of one body (the tracker's `occlusion` slot): keep(center (M, 2) px,
    Xc (M, 3) camera frame) -> (M,) bool, False where the line centre or a point `radius` px away
    (CROSS) falls in a cell of `depth` nearer the camera than the line's own point."""

    def __init__(self, depth: np.ndarray, step: int, radius: float):
        self.depth = np.ascontiguousarray(depth, dtype=np.float64)
        self.step = int(step)
        self.radius = float(radius)

    def __call__(self, center: np.ndarray, Xc: np.ndarray) -> np.ndarray:
        h, w = self.depth.shape
        z = Xc[:, 2]
        covered = np.zeros(len(center), dtype=bool)
        for du, dv in CROSS * self.radius:
            j = np.floor((center[:, 0] + du + 0.5) / self.step)
            i = np.floor((center[:, 1] + dv + 0.5) / self.step)
            inside = (j >= 0) & (j < w) & (i >= 0) & (i < h)
            ii, jj = i[inside].astype(np.intp), j[inside].astype(np.intp)
            covered[np.flatnonzero(inside)[self.depth[ii, jj] < z[inside]]] = True
        return ~covered


def front_faces_suffice(mesh) -> bool:
    """True for a closed mesh with consistent outward faces (trimesh.Trimesh): its back faces are
    hidden behind its front faces, so rasterising the front faces alone gives the same depth."""
    return bool(mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0)


def rasterise_depth_numpy(vertices, faces, T, intrinsics, step: int, out: np.ndarray, front_only: bool = False) -> None:
    """Reference rasteriser: the depth of the mesh (body-frame vertices (N, 3), faces (F, 3)) at
    pose T into `out` (h, w) (minimum with what is there). Triangles with a vertex closer than 1 mm
    to the camera plane are skipped; with front_only, so are those turned away from the camera
    (positive area in the image, u right and v down: the back faces of a mesh with outward faces,
    hidden behind its front faces when it is closed)."""
    cam = intrinsics
    X = vertices @ T[:3, :3].T + T[:3, 3]
    z = X[:, 2]
    zs = np.where(z > 1e-3, z, 1.0)
    u = cam.fx * X[:, 0] / zs + cam.cx
    v = cam.fy * X[:, 1] / zs + cam.cy
    h, w = out.shape
    off = (step - 1) / 2.0
    for a, b, c in faces[(z[faces] > 1e-3).all(axis=1)]:
        u0, u1, u2, v0, v1, v2 = u[a], u[b], u[c], v[a], v[b], v[c]
        area = (u1 - u0) * (v2 - v0) - (v1 - v0) * (u2 - u0)
        if area == 0.0 or (front_only and area > 0.0):
            continue
        j0 = max(int(np.ceil((min(u0, u1, u2) - off) / step)), 0)
        j1 = min(int(np.floor((max(u0, u1, u2) - off) / step)), w - 1)
        i0 = max(int(np.ceil((min(v0, v1, v2) - off) / step)), 0)
        i1 = min(int(np.floor((max(v0, v1, v2) - off) / step)), h - 1)
        if j0 > j1 or i0 > i1:
            continue
        pu = (np.arange(j0, j1 + 1) * step + off)[None, :]
        pv = (np.arange(i0, i1 + 1) * step + off)[:, None]
        e0 = (u2 - u1) * (pv - v1) - (v2 - v1) * (pu - u1)
        e1 = (u0 - u2) * (pv - v2) - (v0 - v2) * (pu - u2)
        e2 = (u1 - u0) * (pv - v0) - (v1 - v0) * (pu - u0)
        inside = ((e0 >= 0) & (e1 >= 0) & (e2 >= 0)) if area > 0 else ((e0 <= 0) & (e1 <= 0) & (e2 <= 0))
        if not inside.any():
            continue
        depth = area / (e0 / z[a] + e1 / z[b] + e2 / z[c])
        block = out[i0:i1 + 1, j0:j1 + 1]
        np.minimum(block, np.where(inside, depth, np.inf), out=block)
