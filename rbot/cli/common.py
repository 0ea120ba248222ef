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


def refuse_inputs_at_outputs(inputs, outputs, fix: str) -> None:
    """Refuse when a file the command will write (`outputs`) is one of the `inputs` under any name
    (the same path, a symbolic or a hard link): an output folder may hold the inputs, but the
    command must never replace one. The inputs are read into memory before anything is written."""
    import os

    from ..errors import InputError

    ids = {}
    for inp in inputs:
        try:
            st = os.stat(inp)
        except (OSError, ValueError, TypeError):
            continue  # a missing input is its reader's error
        ids[(st.st_dev, st.st_ino)] = inp
    if not ids:
        return
    for out in outputs:
        try:
            st = os.stat(out)
        except (OSError, ValueError):
            continue
        inp = ids.get((st.st_dev, st.st_ino))
        if inp is not None:
            same = "" if os.path.abspath(out) == os.path.abspath(inp) else f" (the same file as {out})"
            raise InputError(f"input {inp} is where this command writes {out}{same}; it would be replaced: "
                             f"{fix}")
