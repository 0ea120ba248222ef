"""Off-screen rendering with pyrender on OSMesa: the one module of rbot that talks OpenGL.

Scenes are expressed in the OpenCV camera frame (x right, y down, z forward); bodies are
placed with their T_camera_body.  The OpenCV -> OpenGL change (pixel centres at +0.5, y up,
looking down -z) happens here and nowhere else.  Nothing here is imported by `import rbot`.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from ..camera import Intrinsics
from ..errors import RenderError

_GL_FROM_CV = np.diag([1.0, -1.0, -1.0, 1.0])
_pyrender = None


def _import_pyrender():
    """Import pyrender for OSMesa once, with the numpy 2 and shader-cache fixes."""
    global _pyrender
    if _pyrender is not None:
        return _pyrender
    import ctypes.util

    current = os.environ.get("PYOPENGL_PLATFORM")
    if current not in (None, "osmesa"):
        raise RenderError(f"PYOPENGL_PLATFORM={current!r} is set; rbot renders with OSMesa: unset it or set "
                          "it to 'osmesa' before importing anything that uses OpenGL")
    os.environ["PYOPENGL_PLATFORM"] = "osmesa"
    if ctypes.util.find_library("OSMesa") is None:
        raise RenderError("OSMesa is not installed; on Debian/Ubuntu run `apt-get install libosmesa6 libgl1` "
                          "(scripts/setup_env.sh does this)")
    if not hasattr(np, "infty"):
        np.infty = np.inf  # pyrender 0.1.45 still uses np.infty, removed in numpy 2
    try:
        import pyrender
        from pyrender.shader_program import ShaderProgram, ShaderProgramCache
    except ImportError as exc:
        raise RenderError(f"cannot import pyrender ({exc}); run scripts/setup_env.sh, or pip install "
                          "'PyOpenGL>=3.1.4' pyglet and pyrender==0.1.45 with --no-deps") from exc

    class StableShaderCache(ShaderProgramCache):
        """One compiled program set per renderer.  pyrender keys its cache on the current GL
        context object, which PyOpenGL on OSMesa hands back as a new ctypes object on every
        call: every render missed the cache and leaked freshly compiled shaders (~3 MB/frame)."""

        def get_program(self, vertex_shader, fragment_shader, geometry_shader=None, defines=None):
            defines = dict(defines or {})
            files = [f for f in (vertex_shader, fragment_shader, geometry_shader) if f is not None]
            key = (tuple(os.path.basename(f) for f in files), tuple(sorted(defines.items())))
            prog = self._program_cache.get(key)
            if prog is None:
                paths = [os.path.join(self.shader_dir, f) for f in files] + [None] * (3 - len(files))
                prog = ShaderProgram(vertex_shader=paths[0], fragment_shader=paths[1],
                                     geometry_shader=paths[2], defines=defines)
                self._program_cache[key] = prog
            return prog

    pyrender._rbot_stable_cache = StableShaderCache
    _pyrender = pyrender
    return pyrender


@dataclass(frozen=True)
class Light:
    """A light in the camera frame. kind 'directional': `direction` (unit, where the light
    travels); kind 'point': `position` (m).  `color` RGB in 0..1, `intensity` in pyrender units
    (W/m^2 for directional, W for point lights)."""

    kind: str = "directional"
    direction: tuple = (0.0, 0.3, 1.0)
    position: tuple = (0.0, 0.0, 0.0)
    color: tuple = (1.0, 1.0, 1.0)
    intensity: float = 3.0


@dataclass(frozen=True)
class Lighting:
    lights: tuple = (Light(),)
    ambient: tuple = (0.35, 0.35, 0.35)


@dataclass
class RenderResult:
    """rgb: (H, W, 3) uint8; depth: (H, W) float32 metres (0 where empty);
    masks: (K, H, W) bool, pixels where body k is the visible (nearest) surface."""

    rgb: np.ndarray
    depth: np.ndarray
    masks: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 0), bool))


def _look_along(direction) -> np.ndarray:
    """4x4 node pose whose -z axis is `direction` (for pyrender's directional lights)."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    z = -d
    up = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    return T


class Renderer:
    """Renders bodies at T_camera_body poses with the given intrinsics.

    colors: per body, None to use the mesh's own vertex colours / texture, or an RGB tuple in 0..1.
    """

    def __init__(self, intrinsics: Intrinsics, bodies, colors=None, znear: float = 0.01, zfar: float = 20.0,
                 smooth: bool = False):
        pr = _import_pyrender()
        self.intrinsics = intrinsics
        self._pr = pr
        self.scene = pr.Scene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=[0.35, 0.35, 0.35])
        colors = list(colors) if colors is not None else [None] * len(bodies)
        self.nodes = []
        for body, color in zip(bodies, colors):
            mesh = body.mesh
            if color is not None:
                mat = pr.MetallicRoughnessMaterial(baseColorFactor=[*color, 1.0], metallicFactor=0.0,
                                                   roughnessFactor=0.6)
                prm = pr.Mesh.from_trimesh(mesh, material=mat, smooth=smooth)
            else:
                prm = pr.Mesh.from_trimesh(mesh, smooth=smooth)
                for p in prm.primitives:
                    p.material.metallicFactor = 0.0
                    p.material.roughnessFactor = 0.6
            self.nodes.append(self.scene.add(prm, pose=np.eye(4)))
        c = intrinsics
        cam = pr.IntrinsicsCamera(c.fx, c.fy, c.cx + 0.5, c.cy + 0.5, znear=znear, zfar=zfar)
        self.scene.add(cam, pose=_GL_FROM_CV)
        self._light_nodes = []
        try:
            self._r = pr.OffscreenRenderer(c.width, c.height)
        except Exception as exc:
            raise RenderError(f"cannot create an OSMesa context: {type(exc).__name__}: {exc}") from exc
        self._r._renderer._program_cache = pr._rbot_stable_cache()
        self._seg_map = {n: (i + 1, 0, 0) for i, n in enumerate(self.nodes)}

    def _set_lighting(self, lighting: Lighting):
        pr = self._pr
        for n in self._light_nodes:
            self.scene.remove_node(n)
        self._light_nodes = []
        self.scene.ambient_light = np.asarray(lighting.ambient, dtype=np.float64)
        for L in lighting.lights:
            if L.kind == "directional":
                light = pr.DirectionalLight(color=L.color, intensity=L.intensity)
                pose = _look_along(L.direction)  # the scene's world frame is the CV camera frame
            elif L.kind == "point":
                light = pr.PointLight(color=L.color, intensity=L.intensity)
                pose = np.eye(4)
                pose[:3, 3] = L.position
            else:
                raise RenderError(f"unknown light kind {L.kind!r}: use 'directional' or 'point'")
            self._light_nodes.append(self.scene.add(light, pose=pose))

    def render(self, poses, lighting: Lighting = Lighting(), background: np.ndarray | None = None,
               masks: bool = True) -> RenderResult:
        """Render the bodies at `poses` (list of 4x4 T_camera_body; None hides a body) over an
        optional (H, W, 3) uint8 background."""
        if len(poses) != len(self.nodes):
            raise RenderError(f"got {len(poses)} poses for {len(self.nodes)} bodies")
        for node, T in zip(self.nodes, poses):
            node.mesh.is_visible = T is not None
            if T is not None:
                self.scene.set_pose(node, np.asarray(T, dtype=np.float64))
        self._set_lighting(lighting)
        pr = self._pr
        color, depth = self._r.render(self.scene, flags=pr.RenderFlags.RGBA)
        color = np.ascontiguousarray(color[..., :3])
        depth = np.asarray(depth, dtype=np.float32)
        H, W = depth.shape
        if masks:
            seg, _ = self._r.render(self.scene, flags=pr.RenderFlags.SEG, seg_node_map=self._seg_map)
            ids = seg[..., 0]
            m = np.stack([ids == (i + 1) for i in range(len(self.nodes))]) if self.nodes else np.zeros((0, H, W), bool)
        else:
            m = np.zeros((0, H, W), bool)
        if background is not None:
            bg = np.asarray(background)
            if bg.shape != (H, W, 3) or bg.dtype != np.uint8:
                raise RenderError(f"background must be ({H}, {W}, 3) uint8, got {bg.shape} {bg.dtype}")
            fg = depth > 0
            color = np.where(fg[..., None], color, bg)
        return RenderResult(rgb=color, depth=depth, masks=m)

    def close(self):
        if getattr(self, "_r", None) is not None:
            self._r.delete()
            self._r = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

