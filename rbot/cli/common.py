"""Helpers shared by the commands: the bundled meshes, centred bodies, unique body names."""
from __future__ import annotations

from pathlib import Path

BUNDLED = Path(__file__).resolve().parent.parent.parent / "meshes"


def centred_body(path, unit, center: bool, name: str | None = None):
    """Body from a mesh file; center=True moves the origin to the bounding-box middle (as RBOT)."""
    import numpy as np
    import trimesh

    from ..body import Body, _load_mesh_file, parse_unit

    if not center:
        return Body.from_file(path, unit, name=name)
    try:  # centre before Body's checks, so that a mesh far from its origin is accepted
        mesh = _load_mesh_file(Path(path))
    except Exception:
        mesh = None
    v = np.asarray(mesh.vertices, dtype=np.float64) * parse_unit(unit) if isinstance(mesh, trimesh.Trimesh) else None
    if v is None or len(v) == 0 or not np.isfinite(v).all():
        return Body.from_file(path, unit, name=name)  # Body gives the error message
    T = np.eye(4)
    T[:3, 3] = -0.5 * (v.min(axis=0) + v.max(axis=0))
    return Body.from_trimesh(mesh, unit, T_body_mesh=T, name=name or Path(path).stem, source=str(path))


def unique_names(paths) -> list[str]:
    """Body names from mesh file stems; repeated stems get a suffix (_2, _3, ...)."""
    names, seen = [], {}
    for p in paths:
        stem = Path(p).stem
        seen[stem] = seen.get(stem, 0) + 1
        names.append(stem if seen[stem] == 1 else f"{stem}_{seen[stem]}")
    if len(set(names)) != len(names):  # a suffixed name equal to another file's stem
        names = [f"{n}_{k}" for k, n in enumerate(names)]
    return names
