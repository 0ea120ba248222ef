"""Generate the bundled meshes in meshes/ from trimesh primitives (metres).

Each mesh is a union of overlapping primitives (kept as separate components rather than a
boolean union, which needs no extra dependency and exercises multi-component meshes), centred
on its bounding-box middle as in RBOT, meant to be asymmetric so that all 6 degrees of freedom
are observable (the mug is not: upside down about the line through its handle its silhouette is
the same, see meshes/README.md), and coloured per part with vertex colours.  Run: python scripts/make_meshes.py
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from trimesh.creation import box, cone, cylinder, icosphere, torus
from trimesh.transformations import rotation_matrix, translation_matrix

OUT = Path(__file__).resolve().parent.parent / "meshes"


def _part(mesh, rgb, T=None):
    if T is not None:
        mesh.apply_transform(T)
    mesh.visual = trimesh.visual.ColorVisuals(mesh, vertex_colors=np.tile([*rgb, 255], (len(mesh.vertices), 1)))
    return mesh


def _finish(parts):
    m = trimesh.util.concatenate(parts)
    m.apply_translation(-m.bounds.mean(axis=0))
    return m


def lbracket():
    """Plain grey L-bracket with a round boss and a gusset: 120 x 80 x 40 mm."""
    g = (150, 150, 160)
    return _finish([
        _part(box([0.12, 0.02, 0.04]), g, translation_matrix([0.0, 0.0, 0.0])),
        _part(box([0.02, 0.08, 0.04]), g, translation_matrix([-0.05, 0.04, 0.0])),
        _part(cylinder(0.012, 0.03, sections=40), g,
              translation_matrix([0.04, 0.02, 0.0]) @ rotation_matrix(np.pi / 2, [1, 0, 0])),
        _part(box([0.03, 0.03, 0.01]), g,
              translation_matrix([-0.03, 0.02, 0.015]) @ rotation_matrix(np.pi / 4, [0, 0, 1])),
    ])


def mug():
    """Red mug with a white handle and a blue band: 80 mm across, 100 mm high."""
    body = _part(trimesh.creation.annulus(0.031, 0.04, 0.1, sections=48), (200, 40, 40))
    bottom = _part(cylinder(0.0315, 0.008, sections=48), (200, 40, 40), translation_matrix([0, 0, -0.046]))
    band = _part(trimesh.creation.annulus(0.0399, 0.0412, 0.015, sections=48), (40, 60, 200),
                 translation_matrix([0, 0, 0.02]))
    handle = _part(torus(0.026, 0.0065, major_sections=32, minor_sections=12), (235, 235, 225),
                   translation_matrix([0.058, 0, 0.0]) @ rotation_matrix(np.pi / 2, [1, 0, 0]))
    return _finish([body, bottom, band, handle])


def house():
    """House: yellow walls, red roof prism, brown chimney, green door: 140 x 100 x 120 mm."""
    walls = _part(box([0.14, 0.1, 0.07]), (230, 200, 80), translation_matrix([0, 0, 0.035]))
    tri = np.array([[-0.075, -0.058], [0.075, -0.058], [0.0, 0.0]])
    roof = trimesh.creation.extrude_triangulation(
        np.array([[-0.058, 0.0], [0.058, 0.0], [0.0, 0.05]]), np.array([[0, 1, 2]]), 0.15)
    roof = _part(roof, (190, 40, 30), translation_matrix([-0.075, 0, 0.07]) @ rotation_matrix(np.pi / 2, [0, 1, 0])
                 @ rotation_matrix(np.pi / 2, [0, 0, 1]))
    del tri
    chimney = _part(box([0.02, 0.02, 0.05]), (110, 70, 40), translation_matrix([0.04, 0.025, 0.1]))
    door = _part(box([0.03, 0.004, 0.045]), (40, 140, 60), translation_matrix([-0.03, -0.051, 0.0225]))
    return _finish([walls, roof, chimney, door])


def drill():
    """Cordless drill: blue body, black grip, grey chuck and bit, orange battery: 190 x 60 x 200 mm."""
    body = _part(cylinder(0.03, 0.13, sections=40), (30, 80, 200),
                 translation_matrix([0, 0, 0.16]) @ rotation_matrix(np.pi / 2, [0, 1, 0]))
    chuck = _part(cone(0.022, 0.04, sections=40), (120, 120, 120),
                  translation_matrix([0.065, 0, 0.16]) @ rotation_matrix(np.pi / 2, [0, 1, 0]))
    bit = _part(cylinder(0.004, 0.05, sections=16), (200, 200, 200),
                translation_matrix([0.115, 0, 0.16]) @ rotation_matrix(np.pi / 2, [0, 1, 0]))
    grip = _part(box([0.035, 0.03, 0.12]), (25, 25, 25),
                 translation_matrix([-0.02, 0, 0.09]) @ rotation_matrix(-0.25, [0, 1, 0]))
    battery = _part(box([0.08, 0.06, 0.035]), (240, 130, 20), translation_matrix([-0.015, 0, 0.02]))
    knob = _part(icosphere(2, 0.012), (30, 80, 200), translation_matrix([-0.07, 0, 0.175]))
    return _finish([body, chuck, bit, grip, battery, knob])


MESHES = {"lbracket": lbracket, "mug": mug, "house": house, "drill": drill}


def main():
    OUT.mkdir(exist_ok=True)
    for name, make in MESHES.items():
        m = make()
        path = OUT / f"{name}.obj"
        m.export(path, include_color=True, include_normals=False)
        ext = m.extents * 1000
        print(f"{path.name}: {len(m.vertices)} vertices, {len(m.faces)} faces, {ext[0]:.0f} x {ext[1]:.0f} x "
              f"{ext[2]:.0f} mm, {path.stat().st_size / 1024:.0f} kB")


if __name__ == "__main__":
    main()
