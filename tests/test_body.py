import numpy as np
import pytest
import trimesh
from conftest import MESHES

from rbot.body import Body
from rbot.errors import MeshError


def test_bundled_meshes_load_in_metres():
    for path in sorted(MESHES.glob("*.obj")):
        b = Body.from_file(path, 1.0)
        assert 0.05 < b.diameter < 0.4, path
        assert len(b.mesh_hash) == 64
        assert np.allclose(b.diameter, 2 * np.linalg.norm(b.vertices, axis=1).max())


def test_unit_and_transform(tmp_path):
    m = trimesh.creation.box([100.0, 60.0, 40.0])  # millimetres
    path = tmp_path / "box.stl"
    m.export(path)
    b = Body.from_file(path, "mm")
    assert np.allclose(b.vertices.max(axis=0), [0.05, 0.03, 0.02])
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 0.1]
    b2 = Body.from_file(path, 0.001, T_body_mesh=T)
    assert np.allclose(b2.vertices.max(axis=0), [0.05, 0.03, 0.12])
    assert b2.mesh_hash != b.mesh_hash


def test_hash_depends_on_unit(tmp_path):
    m = trimesh.creation.box([0.1, 0.06, 0.04])
    a = Body.from_trimesh(m, 1.0)
    b = Body.from_trimesh(m, 1.001)
    assert a.mesh_hash != b.mesh_hash
    assert Body.from_trimesh(m, 1.0).mesh_hash == a.mesh_hash


def test_missing_file(tmp_path):
    with pytest.raises(MeshError, match="not found"):
        Body.from_file(tmp_path / "nope.obj", 1.0)


def test_unreadable_and_empty_files(tmp_path):
    p = tmp_path / "garbage.stl"
    p.write_bytes(b"\x00\x01 this is not a mesh")
    with pytest.raises(MeshError):
        Body.from_file(p, 1.0)
    e = tmp_path / "empty.obj"
    e.write_text("# nothing\n")
    with pytest.raises(MeshError, match="no triangles"):
        Body.from_file(e, 1.0)


def test_non_finite_vertices():
    m = trimesh.creation.box([0.1, 0.1, 0.1])
    v = m.vertices.copy()
    v[0, 0] = np.nan
    bad = trimesh.Trimesh(v, m.faces, process=False)
    with pytest.raises(MeshError, match="non-finite"):
        Body.from_trimesh(bad, 1.0)


def test_wrong_unit_is_named():
    mm_box = trimesh.creation.box([100.0, 60.0, 40.0])
    with pytest.raises(MeshError, match=r"unit_in_metres=0.001 \('mm'\)"):
        Body.from_trimesh(mm_box, 1.0)
    m_box = trimesh.creation.box([0.1, 0.06, 0.04])
    with pytest.raises(MeshError, match=r"unit_in_metres=1 \('m'\)"):
        Body.from_trimesh(m_box, "mm")
    with pytest.raises(MeshError, match="unknown unit"):
        Body.from_trimesh(m_box, "furlong")


def test_messy_meshes_still_work():
    from rbot import TemplateConfig, generate_templates

    box = trimesh.creation.box([0.1, 0.06, 0.04])
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-2], process=False)          # not watertight
    dup = trimesh.Trimesh(box.vertices[box.faces].reshape(-1, 3), np.arange(36).reshape(-1, 3), process=False)
    two = trimesh.util.concatenate([box, trimesh.creation.icosphere(1, 0.02).apply_translation([0.08, 0, 0])])
    for m in (open_box, dup, two):
        t = generate_templates(Body.from_trimesh(m, 1.0), TemplateConfig(n_divides=1, n_points=50))
        assert np.isfinite(t.centers).all() and t.centers.shape == (42, 50, 3)
