import json

import numpy as np
import pytest
import trimesh
from conftest import MESHES

from rbot import TemplateConfig, Templates, generate_templates, load_or_generate
from rbot.body import Body
from rbot.errors import InputError, TemplateFileError
from rbot.viewsphere import look_at_rotation, look_at_rotations, view_directions, view_pose

SMALL = TemplateConfig(n_divides=2, n_points=80)


@pytest.fixture(scope="module")
def box_body():
    return Body.from_trimesh(trimesh.creation.box([0.1, 0.06, 0.04]), 1.0, name="box")


@pytest.fixture(scope="module")
def box_templates(box_body):
    return generate_templates(box_body, SMALL)


def boundary_check(body, t, px=0.5):
    """Independent check: for every point, a ray `px` pixels inside (of an image_size-wide view)
    hits the mesh and one `px` outside misses.  Returns the fraction that passes."""
    cfg = t.config
    f = (cfg.image_size - 20) * cfg.sphere_radius / body.diameter
    mesh = trimesh.Trimesh(body.vertices, body.faces, process=False)
    dirs = view_directions(cfg.n_divides)
    passed = []
    for sign, want in ((-1.0, True), (1.0, False)):
        origins, rays = [], []
        for i, p in enumerate(dirs):
            T = view_pose(p, cfg.sphere_radius)
            Xc = t.centers[i] @ T[:3, :3].T + T[:3, 3]
            nc = t.normals[i] @ T[:3, :3].T
            assert np.allclose(nc[:, 2], 0.0, atol=1e-5)  # normal lies in the view's image plane
            uv = f * Xc[:, :2] / Xc[:, 2:3] + sign * px * nc[:, :2]
            d_cam = np.column_stack([uv / f, np.ones(len(uv))])
            d = d_cam @ T[:3, :3]  # R_body_camera @ d
            origins.append(np.tile(p * cfg.sphere_radius, (len(d), 1)))
            rays.append(d / np.linalg.norm(d, axis=1, keepdims=True))
        hit = mesh.ray.intersects_any(np.concatenate(origins), np.concatenate(rays))
        passed.append(hit == want)
    return np.mean(passed[0] & passed[1])


def test_shapes_and_units(box_templates):
    t = box_templates
    assert t.n_views == 162 and t.n_points == 80
    assert np.allclose(np.linalg.norm(t.normals, axis=2), 1.0, atol=1e-5)
    assert np.allclose(np.linalg.norm(t.orientations, axis=1), 1.0)
    assert (t.fg_distances > 0).all() and (t.bg_distances > 0).all()


def test_points_on_silhouette_boundary(box_body, box_templates):
    assert boundary_check(box_body, box_templates) == 1.0


def test_normals_point_outward(box_templates):
    # on a box centred at the origin, the contour normal points away from the centre in the image plane
    t = box_templates
    radial = t.centers - (t.centers * t.orientations[:, None, :]).sum(-1, keepdims=True) * t.orientations[:, None, :]
    assert ((radial * t.normals).sum(-1) > 0).mean() > 0.99


def test_box_distances_known():
    body = Body.from_trimesh(trimesh.creation.box([0.1, 0.06, 0.04]), 1.0)
    t = generate_templates(body, TemplateConfig(n_divides=2, n_points=60))
    i = int(np.argmax(t.orientations @ [0.0, 0.0, -1.0]))  # camera on +z looking down -z
    n = t.normals[i]
    across = np.where(np.abs(n[:, 0]) > 0.99, 0.1, 0.06)  # width of the front face across the normal
    assert np.allclose(t.fg_distances[i], across, atol=1e-3)
    assert np.isinf(t.bg_distances[i]).all()  # convex: nothing behind the contour


def test_hole_gives_finite_background_distance():
    ring = trimesh.creation.annulus(0.03, 0.05, 0.02, sections=64)
    t = generate_templates(Body.from_trimesh(ring, 1.0), TemplateConfig(n_divides=1, n_points=200))
    i = int(np.argmax(t.orientations @ [0.0, 0.0, -1.0]))  # looking through the hole
    r = np.linalg.norm(t.centers[i][:, :2], axis=1)
    inner = r < 0.04
    assert inner.any() and (~inner).any()  # both the outer contour and the hole are sampled
    # inner-contour lines look across the hole: background distance ~ the hole's diameter, in perspective
    assert np.all(np.isfinite(t.bg_distances[i][inner]))
    assert np.allclose(t.bg_distances[i][inner], 0.06, rtol=0.08)


def test_deterministic(box_body, box_templates):
    again = generate_templates(box_body, SMALL)
    assert np.array_equal(again.centers, box_templates.centers)
    other = generate_templates(box_body, TemplateConfig(n_divides=2, n_points=80, seed=1))
    assert not np.array_equal(other.centers, box_templates.centers)


def test_closest_view(box_templates):
    t = box_templates
    dirs = view_directions(2)
    for i in (0, 17, 100):
        T = view_pose(dirs[i], 0.6)
        assert t.closest_view(T) == i


def test_round_trip(tmp_path, box_body, box_templates):
    path = box_templates.save(tmp_path / "box.npz")
    t = Templates.load(path, body=box_body, config=SMALL)
    for k in ("orientations", "centers", "normals", "fg_distances", "bg_distances"):
        assert np.array_equal(getattr(t, k), getattr(box_templates, k))
    assert t.config == SMALL and t.mesh_hash == box_body.mesh_hash


def test_refuses_other_mesh_and_config(tmp_path, box_templates):
    path = box_templates.save(tmp_path / "box.npz")
    other = Body.from_trimesh(trimesh.creation.box([0.1, 0.06, 0.05]), 1.0)
    with pytest.raises(TemplateFileError, match="another mesh"):
        Templates.load(path, body=other)
    with pytest.raises(TemplateFileError, match="other parameters"):
        Templates.load(path, config=TemplateConfig(n_divides=2, n_points=80, seed=3))


def test_load_or_generate_regenerates_stale_cache(tmp_path, box_templates):
    path = box_templates.save(tmp_path / "cache.npz")
    other = Body.from_trimesh(trimesh.creation.box([0.1, 0.06, 0.05]), 1.0)
    t = load_or_generate(other, SMALL, path, replace_stale=True)
    assert t.mesh_hash == other.mesh_hash
    assert Templates.load(path).mesh_hash == other.mesh_hash


def test_load_or_generate_never_overwrites_a_named_file(tmp_path, box_body, box_templates):
    path = box_templates.save(tmp_path / "my_part.npz")
    before = path.read_bytes()
    other = Body.from_trimesh(trimesh.creation.box([0.1, 0.06, 0.05]), 1.0)
    with pytest.raises(TemplateFileError, match="another mesh"):
        load_or_generate(other, SMALL, path)
    with pytest.raises(TemplateFileError, match="other parameters"):
        load_or_generate(box_body, TemplateConfig(n_divides=1, n_points=30), path)
    assert path.read_bytes() == before


def test_truncated_and_corrupted(tmp_path, box_templates):
    path = box_templates.save(tmp_path / "box.npz")
    data = path.read_bytes()
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(data[: len(data) // 2])
    with pytest.raises(TemplateFileError, match="truncated or corrupted"):
        Templates.load(trunc)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file at all")
    with pytest.raises(TemplateFileError):
        Templates.load(junk)
    with pytest.raises(TemplateFileError, match="not found"):
        Templates.load(tmp_path / "missing.npz")


def test_edited_arrays_and_version(tmp_path, box_templates):
    path = box_templates.save(tmp_path / "box.npz")
    with np.load(path) as z:
        d = {k: z[k] for k in z.files}
    d["centers"] = d["centers"] * 1.01
    edited = tmp_path / "edited.npz"
    np.savez(edited, **d)
    with pytest.raises(TemplateFileError, match="checksum"):
        Templates.load(edited)
    h = json.loads(str(d["header"]))
    h["version"] = 99
    d["header"] = np.array(json.dumps(h))
    np.savez(tmp_path / "v99.npz", **d)
    with pytest.raises(TemplateFileError, match="version 99"):
        Templates.load(tmp_path / "v99.npz")


def test_sphere_radius_too_small(box_body):
    with pytest.raises(InputError, match="sphere_radius"):
        generate_templates(box_body, TemplateConfig(n_divides=0, n_points=10, sphere_radius=0.05))


@pytest.mark.parametrize("kw", [dict(n_divides=7), dict(n_points=0), dict(sphere_radius=-1.0), dict(seed=-2)])
def test_bad_config(kw):
    with pytest.raises(InputError):
        TemplateConfig(**kw)


@pytest.mark.parametrize("name", ["mug", "drill", "house", "lbracket"])
def test_bundled_meshes_on_boundary(name):
    # n_divides=2 has views in the meshes' symmetry planes, where whole rims project onto one line
    body = Body.from_file(MESHES / f"{name}.obj", 1.0)
    t = generate_templates(body, TemplateConfig(n_divides=2, n_points=100))
    assert boundary_check(body, t) == 1.0


def _view_rays_hit(mesh, direction, radius, focal, uv):
    """Embree: does the ray from the view camera through view-image points uv (M, 2) hit?"""
    R = look_at_rotation(direction)
    d = np.column_stack([uv / focal, np.ones(len(uv))]) @ R.T
    return mesh.ray.intersects_any(np.tile(direction * radius, (len(d), 1)),
                                   d / np.linalg.norm(d, axis=1, keepdims=True))


@pytest.mark.parametrize("name", ["lbracket", "mug"])
def test_silhouette_coverage_matches_ray_casting(name):
    """The generator's 2-D silhouette says 'covered' exactly where embree hits: at random points and
    0.05 px either side of contour points, in views inside and outside the symmetry planes."""
    from rbot._template_kernels import covered
    from rbot.template_generation import _MeshEdges, _Silhouettes

    body = Body.from_file(MESHES / f"{name}.obj", 1.0)
    mesh = trimesh.Trimesh(body.vertices, body.faces, process=False)
    cfg = TemplateConfig(n_divides=2, n_points=50)
    focal = (cfg.image_size - 20) * cfg.sphere_radius / body.diameter
    t = generate_templates(body, cfg)
    dirs = view_directions(2)
    rng = np.random.default_rng(7)
    views = [int(np.argmax(dirs @ [1.0, 0.0, 0.0])), int(np.argmax(dirs @ [0.0, 0.0, 1.0]))]
    views += rng.choice(len(dirs), 4, replace=False).tolist()
    sil = _Silhouettes(_MeshEdges(body.merged_mesh()), look_at_rotations(dirs[views]), dirs[views] * cfg.sphere_radius,
                       focal, cfg.image_size / 2)
    for k, i in enumerate(views):
        T = view_pose(dirs[i], cfg.sphere_radius)
        Xc = t.centers[i] @ T[:3, :3].T + T[:3, 3]
        q = focal * Xc[:, :2] / Xc[:, 2:3]
        n = (t.normals[i] @ T[:3, :3].T)[:, :2]
        uv = np.vstack([rng.uniform(-1100, 1100, (3000, 2)), q - 0.05 * n, q + 0.05 * n])
        got = covered(np.full(len(uv), k), uv, sil.sil)
        want = _view_rays_hit(mesh, dirs[i], cfg.sphere_radius, focal, uv)
        # embree casts in float32: a ray is off by ~6e-8 rad, 5e-4 px at this focal length, so a
        # random point within that of the outline (~1e-6 of them) may fall either way; the points
        # 0.05 px off the contour (100x that) must all agree
        n = len(uv) - 2 * len(q)
        assert np.array_equal(got[n:], want[n:]), f"view {i}: contour points disagree"
        assert np.sum(got[:n] != want[:n]) <= 1, f"view {i}: {np.sum(got[:n] != want[:n])} random points disagree"


def test_distances_match_a_ray_march():
    """Foreground / background distances against an embree march in 0.25-px steps (mug: the handle
    gives finite background distances)."""
    body = Body.from_file(MESHES / "mug.obj", 1.0)
    mesh = trimesh.Trimesh(body.vertices, body.faces, process=False)
    cfg = TemplateConfig(n_divides=1, n_points=40)
    focal = (cfg.image_size - 20) * cfg.sphere_radius / body.diameter
    t = generate_templates(body, cfg)
    steps = np.arange(0.5, 2200.0, 0.25)
    n_finite_bg = 0
    for i, p in enumerate(view_directions(1)):
        T = view_pose(p, cfg.sphere_radius)
        Xc = t.centers[i] @ T[:3, :3].T + T[:3, 3]
        q = focal * Xc[:, :2] / Xc[:, 2:3]
        n = (t.normals[i] @ T[:3, :3].T)[:, :2]
        px = Xc[:, 2] / focal  # metres per view pixel at the point
        for sign, stored in ((-1.0, t.fg_distances[i] / px), (1.0, t.bg_distances[i] / px)):
            pts = q[:, None, :] + sign * steps[None, :, None] * n[:, None, :]
            hit = _view_rays_hit(mesh, p, cfg.sphere_radius, focal, pts.reshape(-1, 2)).reshape(len(q), -1)
            change = hit != (sign < 0)
            if sign > 0:  # the background line ends at the view image's border
                change &= np.cumsum(~(np.abs(pts) <= cfg.image_size / 2).all(axis=2), axis=1) == 0
            marched = np.where(change.any(axis=1), steps[change.argmax(axis=1)], np.inf)
            assert np.array_equal(np.isfinite(marched), np.isfinite(stored)), f"view {i}"
            fin = np.isfinite(marched)
            assert np.all(np.abs(marched[fin] - stored[fin]) <= 0.3), f"view {i}"
            n_finite_bg += int(sign > 0) * int(fin.sum())
    assert n_finite_bg > 10


@pytest.mark.parametrize("name, T_z", [("schauma.obj", -0.097), ("stabilo.obj", 0.05), ("triangle.obj", 0.0)])
def test_shared_meshes_on_boundary(shared_meshes, name, T_z):
    T = np.eye(4)
    T[2, 3] = T_z
    body = Body.from_file(shared_meshes / name, 1.0, T_body_mesh=T)
    t = generate_templates(body, TemplateConfig(n_divides=1, n_points=100))
    assert boundary_check(body, t) == 1.0


def test_cache_from_an_older_generator_is_regenerated(tmp_path, box_body, box_templates):
    import dataclasses

    old = dataclasses.replace(box_templates, generator_revision=1)
    path = old.save(tmp_path / "old.npz")
    assert Templates.load(path).generator_revision == 1  # still a readable file
    t = load_or_generate(box_body, SMALL, path, replace_stale=True)
    assert t.generator_revision == Templates.load(path).generator_revision > 1
    old.save(path)
    with pytest.raises(TemplateFileError, match="older template generator"):
        load_or_generate(box_body, SMALL, path)  # a file the user named is refused, not replaced
