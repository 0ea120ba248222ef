import subprocess
import sys

import numpy as np
import pytest
import trimesh
from conftest import requires_render

from rbot import Body, Intrinsics
from rbot.errors import RenderError

pytestmark = requires_render

CAM = Intrinsics(500.0, 510.0, 159.5, 119.5, 320, 240)


@pytest.fixture(scope="module")
def sphere():
    return Body.from_trimesh(trimesh.creation.icosphere(5, 0.02), 1.0, name="sphere")


def _pose(t):
    T = np.eye(4)
    T[:3, 3] = t
    return T


def test_sphere_centroid_matches_projection(sphere):
    from rbot.bench.render import Renderer

    r = Renderer(CAM, [sphere], colors=[(0.8, 0.2, 0.2)])
    for t in ([0.0, 0.0, 0.5], [0.031, -0.022, 0.6], [-0.05, 0.04, 0.45]):
        m = r.render([_pose(t)]).masks[0]
        v, u = np.nonzero(m)
        # the centroid of a sphere's silhouette is (to first order) the projection of its centre
        uv = CAM.project(np.array([t]))[0]
        # perspective shifts the ellipse centre outward by ~r^2 x / z^3 * f: correct for it exactly
        assert abs(u.mean() - uv[0]) < 0.1 + abs(uv[0] - CAM.cx) * (0.02 / t[2]) ** 2
        assert abs(v.mean() - uv[1]) < 0.1 + abs(uv[1] - CAM.cy) * (0.02 / t[2]) ** 2


def test_depth_matches_ray_cast(sphere):
    from rbot.bench.render import Renderer

    T = _pose([0.01, 0.0, 0.5])
    res = Renderer(CAM, [sphere]).render([T])
    vs, us = np.nonzero(res.depth > 0)
    sel = np.random.default_rng(0).choice(len(us), 200, replace=False)
    uv = np.column_stack([us[sel], vs[sel]]).astype(float)
    d = np.column_stack([(uv[:, 0] - CAM.cx) / CAM.fx, (uv[:, 1] - CAM.cy) / CAM.fy, np.ones(len(uv))])
    origins = np.tile(-T[:3, 3], (len(d), 1))  # camera centre in the body frame (identity rotation)
    locs, idx, _ = sphere.mesh.ray.intersects_location(origins, d / np.linalg.norm(d, axis=1, keepdims=True),
                                                       multiple_hits=False)
    z_ray = locs[:, 2] + T[2, 3]
    z_gl = res.depth[vs[sel][idx], us[sel][idx]]
    assert np.median(np.abs(z_ray - z_gl)) < 1e-5


def test_masks_and_background(sphere):
    from rbot.bench.render import Renderer

    big = Body.from_trimesh(trimesh.creation.icosphere(3, 0.03), 1.0, name="big")
    r = Renderer(CAM, [sphere, big])
    bg = np.full((240, 320, 3), 77, np.uint8)
    res = r.render([_pose([0.0, 0.0, 0.6]), _pose([0.02, 0.0, 0.4])], background=bg)
    far, near = res.masks
    assert near.sum() > 0 and far.sum() > 0
    assert not (far & near).any()  # the nearer body hides part of the far one
    alone = r.render([_pose([0.0, 0.0, 0.6]), None]).masks[0]
    assert alone.sum() > far.sum()
    outside = ~(far | near)
    assert (res.rgb[outside] == 77).all()


def test_memory_stays_flat(sphere):
    import resource

    from rbot.bench.render import Renderer

    r = Renderer(CAM, [sphere])
    for _ in range(30):
        r.render([_pose([0.0, 0.0, 0.5])])
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    for _ in range(300):
        r.render([_pose([0.0, 0.0, 0.5])])
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mb < 30  # pyrender's per-frame shader leak was ~3 MB/frame (~900 MB here)


def test_import_rbot_does_not_import_opengl():
    code = ("import sys, rbot, rbot.tracker, rbot.bench.protocol, rbot.templates; "
            "bad = [m for m in ('OpenGL', 'pyrender', 'pyglet') if m in sys.modules]; print(bad); "
            "sys.exit(1 if bad else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_clear_error_without_osmesa(monkeypatch):
    import ctypes.util

    import rbot.bench.render as render

    monkeypatch.setattr(render, "_pyrender", None)
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: None)
    with pytest.raises(RenderError, match="apt-get install libosmesa6"):
        render._import_pyrender()


def test_textured_mesh_and_point_light(tmp_path):
    """An OBJ + MTL + image texture renders with its texture colours; a point light lights it."""
    from PIL import Image

    from rbot.bench.render import Light, Lighting, Renderer

    box = trimesh.creation.box([0.1, 0.1, 0.1])
    uv = np.column_stack([(box.vertices[:, 0] > 0).astype(float), (box.vertices[:, 1] > 0).astype(float)])
    tex = np.zeros((2, 2, 3), np.uint8)
    tex[:, 0] = (255, 0, 0)
    tex[:, 1] = (0, 0, 255)
    box.visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(tex))
    box.export(tmp_path / "box.obj")
    assert (tmp_path / "box.obj").exists() and any(tmp_path.glob("*.mtl")) and any(tmp_path.glob("*.png"))
    body = Body.from_file(tmp_path / "box.obj", 1.0)
    r = Renderer(CAM, [body])
    T = _pose([0.0, 0.0, 0.5])
    T[:3, :3] = trimesh.transformations.rotation_matrix(0.5, [1, 1, 0])[:3, :3]
    lit = Lighting(lights=(Light(kind="point", position=(0.0, 0.0, 0.0), intensity=2.0),), ambient=(0.2, 0.2, 0.2))
    res = r.render([T], lighting=lit)
    px = res.rgb[res.masks[0]].astype(int)
    assert (px[:, 0] > px[:, 2] + 30).any() and (px[:, 2] > px[:, 0] + 30).any()  # both texture colours
    dark = r.render([T], lighting=Lighting(lights=(Light(kind="point", intensity=0.0),), ambient=(0.0, 0.0, 0.0)))
    assert dark.rgb[dark.masks[0]].mean() < px.mean() / 3
