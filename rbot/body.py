"""Rigid bodies: a mesh in the body frame, in metres, with its diameter and content hash."""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import MeshError
from .geometry import check_pose

#: Diameters outside this range (metres) almost always mean a wrong unit_in_metres.
MIN_DIAMETER_M = 0.005
MAX_DIAMETER_M = 5.0

_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "um": 1e-6, "in": 0.0254}


def parse_unit(unit) -> float:
    """'mm', 'cm', 'm', 'in' or a positive number of metres per mesh unit -> metres per unit."""
    if isinstance(unit, str):
        key = unit.strip().lower()
        if key in _UNITS:
            return _UNITS[key]
        try:
            unit = float(key)
        except ValueError:
            raise MeshError(f"unknown unit {unit!r}: use one of {sorted(_UNITS)} or metres per mesh unit "
                            "(e.g. 0.001 for millimetres)") from None
    if isinstance(unit, (bool, np.bool_)) or not isinstance(unit, (int, float, np.integer, np.floating)):
        raise MeshError(f"unit_in_metres must be one of {sorted(_UNITS)} or a positive number of metres per mesh "
                        f"unit (e.g. 0.001 for millimetres), got {unit!r} ({type(unit).__name__})")
    try:
        unit = float(unit)
    except OverflowError:  # an int beyond float range
        unit = float("inf")
    if not np.isfinite(unit) or unit <= 0:
        raise MeshError(f"unit_in_metres must be a positive number, got {unit}")
    return unit


def _suggest_unit(diameter_in_file_units: float) -> str:
    for name, scale in (("m", 1.0), ("mm", 0.001), ("cm", 0.01)):
        d = diameter_in_file_units * scale
        if 0.02 <= d <= 2.0:
            return f"unit_in_metres={scale:g} ('{name}') (on the command line: --unit {name})"
    return "the unit_in_metres that gives the object its real size"


@dataclass(frozen=True, eq=False)
class Body:
    """A rigid body.

    mesh: trimesh.Trimesh with vertices in the body frame, metres (visual kept for rendering).
    diameter: 2 x the largest vertex distance from the body origin (m).
    mesh_hash: sha256 of the body-frame vertices and faces (hex).
    """

    name: str
    mesh: object
    unit_in_metres: float
    T_body_mesh: np.ndarray
    diameter: float
    mesh_hash: str
    source: str = ""
    _merged: list = field(default_factory=list, repr=False)

    @classmethod
    def from_file(cls, path, unit_in_metres, T_body_mesh=None, name: str | None = None) -> "Body":
        """Load OBJ/PLY/STL/... through trimesh.

        unit_in_metres: metres per mesh unit (0.001 for a mesh in millimetres) or 'mm'/'cm'/'m'.
        T_body_mesh: optional 4x4 pose of the mesh frame in the body frame (translation in metres).
        """
        import trimesh

        path = Path(path)
        if not path.exists():
            raise MeshError(f"mesh file not found: {path}")
        if not path.is_file():
            raise MeshError(f"mesh path is not a file: {path}")
        try:
            loaded = _load_mesh_file(path)
        except MeshError:
            raise
        except ImportError:  # trimesh guessing an encoding of garbage (charset_normalizer), a missing plugin, ...
            raise MeshError(f"cannot read mesh {path}: it is not a readable {path.suffix[1:].upper() or 'mesh'} "
                            "file (damaged, or another format under this suffix)") from None
        except Exception as exc:  # trimesh raises many types for bad files
            raise MeshError(f"cannot read mesh {path}: {type(exc).__name__}: {exc}") from exc
        if isinstance(loaded, trimesh.Scene):  # empty scene when the file holds no geometry
            raise MeshError(f"mesh file {path} contains no triangles")
        return cls.from_trimesh(loaded, unit_in_metres, T_body_mesh, name=name or path.stem, source=str(path))

    @classmethod
    def from_trimesh(cls, mesh, unit_in_metres=1.0, T_body_mesh=None, name: str = "body", source: str = "") -> "Body":
        """Build a body from a trimesh.Trimesh given in mesh units (copied, never modified)."""
        import trimesh

        if not isinstance(mesh, trimesh.Trimesh):
            raise MeshError(f"expected a trimesh.Trimesh, got {type(mesh).__name__}")
        unit = parse_unit(unit_in_metres)
        where = source or name
        if len(mesh.faces) == 0 or len(mesh.vertices) == 0:
            raise MeshError(f"mesh {where} contains no triangles")
        v = np.asarray(mesh.vertices, dtype=np.float64)
        if not np.all(np.isfinite(v)):
            raise MeshError(f"mesh {where} has non-finite (NaN or inf) vertex coordinates")
        T = np.eye(4) if T_body_mesh is None else check_pose(T_body_mesh, "T_body_mesh")
        m = mesh.copy()
        m.apply_scale(unit)
        m.apply_transform(T)
        vb = np.asarray(m.vertices, dtype=np.float64)
        diameter = 2.0 * float(np.sqrt((vb * vb).sum(axis=1).max()))
        extent = float(np.linalg.norm(vb.max(axis=0) - vb.min(axis=0)))
        far = diameter > MAX_DIAMETER_M or (diameter > 3.0 * extent and extent >= MIN_DIAMETER_M)
        if far and MIN_DIAMETER_M <= extent <= MAX_DIAMETER_M:
            # a plausible size, but the origin (the centre of the view sphere and of every rotation) lies far off
            centre = 0.5 * (vb.max(axis=0) + vb.min(axis=0))
            raise MeshError(
                f"mesh {where} is {extent:.4g} m across (a plausible size, so the unit is right) but its origin is "
                f"{np.linalg.norm(centre):.3g} m from its geometry, so the body is {diameter:.3g} m in diameter "
                "around its origin; centre it: pass T_body_mesh with translation "
                f"{np.round(-centre, 6).tolist()} m (rbot render-sequence centres meshes itself)")
        if diameter > MAX_DIAMETER_M or diameter < MIN_DIAMETER_M:
            raw = diameter / unit
            raise MeshError(
                f"mesh {where} is {diameter:.4g} m across with unit_in_metres={unit:g}, which is implausible "
                f"for a tracked object ({MIN_DIAMETER_M} m to {MAX_DIAMETER_M} m); the file is {raw:.4g} units "
                f"across, so pass {_suggest_unit(raw)}")
        faces = np.asarray(m.faces, dtype=np.int64)
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(vb).tobytes())
        h.update(np.ascontiguousarray(faces).tobytes())
        return cls(name=name, mesh=m, unit_in_metres=unit, T_body_mesh=T, diameter=diameter,
                   mesh_hash=h.hexdigest(), source=source)

    @property
    def vertices(self) -> np.ndarray:
        """(V, 3) vertices in the body frame, metres."""
        return np.asarray(self.mesh.vertices, dtype=np.float64)

    @property
    def faces(self) -> np.ndarray:
        """(F, 3) vertex indices."""
        return np.asarray(self.mesh.faces, dtype=np.int64)

    def merged_mesh(self):
        """Geometry-only copy with duplicate vertices merged (for adjacency and ray casting)."""
        if not self._merged:
            import trimesh

            m = trimesh.Trimesh(self.vertices.copy(), self.faces.copy(), process=False)
            m.merge_vertices(merge_tex=True, merge_norm=True)
            m.update_faces(m.nondegenerate_faces())
            m.remove_unreferenced_vertices()
            if len(m.faces) == 0:
                raise MeshError(f"mesh {self.source or self.name} has only degenerate (zero-area) triangles")
            if not m.is_winding_consistent:
                # silhouettes need consistently wound, outward faces: repair them (body frame unchanged)
                trimesh.repair.fix_normals(m)
            thickness = float(np.ptp(m.vertices @ _principal_axes(m.vertices), axis=0).min())
            if thickness < 1e-3 * self.diameter:
                raise MeshError(f"mesh {self.source or self.name} is flat ({thickness:.2g} m thick, "
                                f"{self.diameter:.3g} m across): seen edge-on it has no silhouette; rbot tracks "
                                "solid bodies, give the part its real thickness")
            self._merged.append(m)
        return self._merged[0]


def _principal_axes(v: np.ndarray) -> np.ndarray:
    """3x3 matrix whose columns are the principal axes of a point set."""
    c = v - v.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    return vt.T


_TEXT_MESH_SUFFIXES = {".obj", ".off"}


def _load_mesh_file(path: Path):
    """trimesh.load for a mesh file; text formats in another encoding than UTF-8 (a Latin-1
    comment, say) are decoded as Latin-1 instead of leaving trimesh to guess."""
    import io

    import trimesh

    if path.suffix.lower() in _TEXT_MESH_SUFFIXES:
        data = path.read_bytes()
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:
            text = data.decode("latin-1")
            resolver = trimesh.resolvers.FilePathResolver(str(path))
            return trimesh.load(io.BytesIO(text.encode("utf-8")), file_type=path.suffix[1:].lower(), force="mesh",
                                process=False, resolver=resolver)
    return trimesh.load(str(path), force="mesh", process=False)
