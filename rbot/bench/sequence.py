"""Seeded RBOT-style sequences: smooth random 6-DoF trajectories with RBOT's motion statistics,
rendered (rbot.render) over moving backgrounds in the four RBOT variants, written in the RBOT
layout (rbot.dataset).  Rendering is imported lazily; trajectories need no OpenGL.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..camera import RBOT_INTRINSICS, Intrinsics
from ..geometry import exp_so3, orthonormalize

#: RBOT's measured motion (evaluation.md section 2).
RBOT_MEAN_TRANSLATION_STEP_M = 0.0156
RBOT_MEAN_ROTATION_STEP_DEG = 7.1
RBOT_DEPTH_RANGE_M = (0.45, 1.08)
RBOT_BORDER_FRACTION = 0.05
OCCLUDER_DISTANCE_M = 0.15
#: the background picture's plane (RGB-D sequences): distance on the optical axis, tilt
BACKGROUND_DEPTH_M = (1.8, 2.8)
BACKGROUND_TILT_DEG = (10.0, 25.0)


def _smooth_noise(rng, n, dims, width):
    """(n, dims) zero-mean unit-variance noise smoothed by a Gaussian of `width` frames."""
    pad = int(4 * width) + 1
    x = rng.standard_normal((n + 2 * pad, dims))
    k = np.exp(-0.5 * (np.arange(-pad, pad + 1) / width) ** 2)
    k /= np.sqrt((k * k).sum())
    out = np.stack([np.convolve(x[:, d], k, mode="valid") for d in range(dims)], axis=1)
    return out[:n]


def _border_fraction(ts, radius, cam):
    z = ts[:, 2]
    u = cam.fx * ts[:, 0] / z + cam.cx
    v = cam.fy * ts[:, 1] / z + cam.cy
    ru, rv = cam.fx * radius / z, cam.fy * radius / z
    out = (u - ru < -0.5) | (u + ru > cam.width - 0.5) | (v - rv < -0.5) | (v + rv > cam.height - 0.5)
    return float(out.mean())


def random_trajectory(n_frames: int, seed: int = 0, diameter: float = 0.2, intrinsics: Intrinsics = RBOT_INTRINSICS,
                      mean_translation_step: float = RBOT_MEAN_TRANSLATION_STEP_M,
                      mean_rotation_step_deg: float = RBOT_MEAN_ROTATION_STEP_DEG,
                      depth_range=RBOT_DEPTH_RANGE_M, border_fraction: float = RBOT_BORDER_FRACTION) -> np.ndarray:
    """(n_frames, 4, 4) smooth random T_camera_body with RBOT's motion statistics.

    Depth stays in depth_range; the mean step between frames is mean_translation_step (m) and
    mean_rotation_step_deg; the lateral spread is tuned so that the body's bounding sphere
    (diameter, m) crosses the image border in about border_fraction of the frames."""
    rng = np.random.default_rng(seed)
    n = int(n_frames)
    # translation: a smooth random curve in the viewing frustum (depth in depth_range, lateral
    # position a fraction of the field of view), sampled densely, then walked along by arc
    # length at the wanted mean step (with a smooth speed variation)
    fine_n = 4 * n + 50
    base = _smooth_noise(rng, fine_n, 3, 48.0)
    z_mid, z_half = 0.5 * (depth_range[0] + depth_range[1]), 0.5 * (depth_range[1] - depth_range[0])
    z = z_mid + z_half * np.tanh(0.9 * base[:, 2])
    half_fov = np.array([(intrinsics.width / 2) / intrinsics.fx, (intrinsics.height / 2) / intrinsics.fy])
    speed = np.clip(1.0 + 0.35 * _smooth_noise(np.random.default_rng([seed, 2]), n - 1, 1, 6.0)[:, 0], 0.2, 2.0)
    walk = np.concatenate([[0.0], np.cumsum(speed)])
    walk *= (n - 1) * mean_translation_step / max(walk[-1], 1e-12)

    def positions(spread):
        curve = np.column_stack([np.tanh(spread * base[:, :2]) * (half_fov * z[:, None]), z])
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
        target = np.mod(walk, 2 * cum[-1])
        target = np.where(target > cum[-1], 2 * cum[-1] - target, target)  # bounce at the curve's end
        return np.stack([np.interp(target, cum, curve[:, d]) for d in range(3)], axis=1)

    lo, hi = 0.0, 3.0
    for _ in range(25):  # bisection on the lateral spread for the border-crossing fraction
        mid = 0.5 * (lo + hi)
        if _border_fraction(positions(mid), diameter / 2, intrinsics) < border_fraction:
            lo = mid
        else:
            hi = mid
    ts = positions(0.5 * (lo + hi))
    # rotation: smoothly varying angular velocity with the wanted mean angle per frame
    omega = _smooth_noise(np.random.default_rng([seed, 3]), n, 3, 8.0)
    omega *= np.radians(mean_rotation_step_deg) / np.linalg.norm(omega, axis=1).mean()
    R = orthonormalize(exp_so3(rng.normal(size=3) * 2.0))
    poses = np.zeros((n, 4, 4))
    for i in range(n):
        poses[i, :3, :3] = R
        poses[i, :3, 3] = ts[i]
        poses[i, 3, 3] = 1.0
        R = orthonormalize(R @ exp_so3(omega[i]))
    return poses


def occluder_trajectory(target: np.ndarray, seed: int = 1, distance: float = OCCLUDER_DISTANCE_M,
                        period_frames: float = 90.0) -> np.ndarray:
    """Occluder poses circling the target at `distance` (m), always nearer the camera."""
    rng = np.random.default_rng(seed)
    n = len(target)
    phase = 2 * np.pi * np.arange(n) / period_frames + 0.6 * _smooth_noise(rng, n, 1, 15.0)[:, 0]
    offsets = np.column_stack([np.cos(phase), np.sin(phase), np.full(n, -0.9)])
    offsets *= distance / np.linalg.norm(offsets, axis=1, keepdims=True)
    rot = random_trajectory(n, seed=seed + 1000, mean_rotation_step_deg=4.0)
    poses = rot.copy()
    poses[:, :3, 3] = target[:, :3, 3] + offsets
    return poses


def motion_statistics(poses: np.ndarray, diameter: float | None = None,
                      intrinsics: Intrinsics = RBOT_INTRINSICS) -> dict:
    """Mean / median / p95 / max translation (mm) and rotation (deg) between frames, depth range,
    and (with the diameter) the fraction of frames whose bounding sphere crosses the border."""
    dt = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1) * 1000
    rel = np.einsum("nji,njk->nik", poses[:-1, :3, :3], poses[1:, :3, :3])
    dr = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    out = {
        "translation_mm": {"mean": dt.mean(), "median": np.median(dt), "p95": np.percentile(dt, 95), "max": dt.max()},
        "rotation_deg": {"mean": dr.mean(), "median": np.median(dr), "p95": np.percentile(dr, 95), "max": dr.max()},
        "depth_m": (poses[:, 2, 3].min(), poses[:, 2, 3].max()),
    }
    if diameter is not None:
        out["border_fraction"] = _border_fraction(poses[:, :3, 3], diameter / 2, intrinsics)
    return out


# ---------------------------------------------------------------------------- backgrounds
def _photo_sources():
    try:
        from skimage import data
    except ImportError:
        return []
    names = ["astronaut", "coffee", "chelsea"]  # cluttered colour photos
    out = []
    for n in names:
        try:
            img = getattr(data, n)()
        except Exception:
            continue
        if img.ndim == 3 and img.shape[2] == 3:
            out.append(np.ascontiguousarray(img.astype(np.uint8)))
    return out


def procedural_background(rng, height: int, width: int) -> np.ndarray:
    """A cluttered, room-like texture: blurred random shapes over gradients plus fine noise."""
    import cv2

    img = np.zeros((height, width, 3), np.float32)
    gy, gx = np.mgrid[0:height, 0:width].astype(np.float32)
    c0, c1 = rng.uniform(40, 200, 3), rng.uniform(40, 200, 3)
    img += c0 + (c1 - c0) * (gx / width)[..., None]
    for _ in range(60):
        color = rng.uniform(0, 255, 3).tolist()
        if rng.random() < 0.5:
            p = (int(rng.uniform(0, width)), int(rng.uniform(0, height)))
            q = (int(p[0] + rng.uniform(-200, 200)), int(p[1] + rng.uniform(-200, 200)))
            cv2.rectangle(img, p, q, color, -1)
        else:
            c = (int(rng.uniform(0, width)), int(rng.uniform(0, height)))
            ax = (int(rng.uniform(10, 120)), int(rng.uniform(10, 120)))
            cv2.ellipse(img, c, ax, float(rng.uniform(0, 180)), 0, 360, color, -1)
    img = cv2.GaussianBlur(img, (0, 0), 2.0)
    img += rng.normal(0, 8, img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


class MovingBackground:
    """A large canvas (a photograph or a procedural texture) seen through a hand-held camera:
    a smooth random similarity warp per frame."""

    def __init__(self, intrinsics: Intrinsics, n_frames: int, seed: int = 0, photo: bool = True):
        import cv2

        rng = np.random.default_rng([seed, 77])
        W, H = intrinsics.width, intrinsics.height
        photos = _photo_sources() if photo else []
        if photos:
            src = photos[int(rng.integers(len(photos)))]
            scale = 2.0 * max(W / src.shape[1], H / src.shape[0])
            canvas = cv2.resize(src, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
            self.source = "photo"
        else:
            canvas = procedural_background(rng, 2 * H, 2 * W)
            self.source = "procedural"
        self.canvas = canvas
        self.size = (W, H)
        m = _smooth_noise(rng, n_frames, 4, 20.0)
        ch, cw = canvas.shape[:2]
        self.cx = cw / 2 + m[:, 0] * (cw - W) * 0.18
        self.cy = ch / 2 + m[:, 1] * (ch - H) * 0.18
        self.angle = m[:, 2] * 4.0
        self.zoom = 1.0 + 0.05 * m[:, 3]
        # the plane the picture sits on (depth only; its own generator leaves the colours as they were)
        prng = np.random.default_rng([seed, 78])
        tilt, azimuth = np.radians(prng.uniform(*BACKGROUND_TILT_DEG)), prng.uniform(0.0, 2 * np.pi)
        self.plane_normal = np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)])
        self.plane_distance = float(prng.uniform(*BACKGROUND_DEPTH_M))  # along the optical axis (m)
        self.intrinsics = intrinsics
        self._depth = None

    def frame(self, i: int) -> np.ndarray:
        import cv2

        W, H = self.size
        M = cv2.getRotationMatrix2D((float(self.cx[i]), float(self.cy[i])), float(self.angle[i]), float(self.zoom[i]))
        M[:, 2] += [W / 2 - self.cx[i], H / 2 - self.cy[i]]
        return cv2.warpAffine(self.canvas, M, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)

    def depth(self, i: int) -> np.ndarray:
        """(H, W) float32 depth (m) of the picture's plane in frame i: a plane fixed per seed,
        BACKGROUND_DEPTH_M away on the optical axis and tilted by BACKGROUND_TILT_DEG, so that the
        background has a depth (a depth image with nothing behind the object is unrealistically easy)."""
        if self._depth is None:
            c, (W, H) = self.intrinsics, self.size
            rx = (np.arange(W) - c.cx) / c.fx
            ry = (np.arange(H) - c.cy) / c.fy
            n = self.plane_normal
            z = self.plane_distance * n[2] / (n[0] * rx[None, :] + n[1] * ry[:, None] + n[2])
            self._depth = z.astype(np.float32)
            self._depth.flags.writeable = False
        return self._depth.copy()


# ---------------------------------------------------------------------------- lighting
def _lighting(kind: str, i: int, rng_seq):
    from .render import Light, Lighting

    if kind == "fixed":
        return Lighting(lights=(Light(direction=(0.3, 0.5, 1.0), intensity=3.0),), ambient=(0.4, 0.4, 0.4))
    d, inten = rng_seq
    return Lighting(lights=(Light(direction=tuple(d[i]), intensity=float(inten[i])),), ambient=(0.3, 0.3, 0.3))


def _dynamic_light_params(n, seed):
    rng = np.random.default_rng([seed, 55])
    m = _smooth_noise(rng, n, 3, 25.0)
    d = np.column_stack([0.8 * np.tanh(m[:, 0]), 0.8 * np.tanh(m[:, 1]), np.ones(n)])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    inten = 3.0 + 1.5 * np.tanh(m[:, 2])
    return d, inten


@dataclass(frozen=True)
class SequenceSpec:
    """What to render. frame_step k renders every k-th pose of the trajectory (k x the motion)."""

    n_frames: int = 1001
    frame_step: int = 1
    seed: int = 0
    variants: tuple = ("a_regular", "b_dynamiclight", "c_noisy", "d_occlusion")
    intrinsics: Intrinsics = RBOT_INTRINSICS
    noise_sigma: float = 25.0
    blur_sigma: float = 0.6
    photo_background: bool = True
    #: c_noisy only: "noise_then_blur" (Gaussian noise, then the camera blur of every variant) or
    #: "blur_then_noise" (the blur first, the noise on top: noise stays sharp, as in real sensors)
    noise_order: str = "noise_then_blur"

    def __post_init__(self):
        if self.noise_order not in ("noise_then_blur", "blur_then_noise"):
            from ..errors import InputError

            raise InputError(f"noise_order must be 'noise_then_blur' or 'blur_then_noise', got {self.noise_order!r}")


def write_sequence(root, bodies: dict, occluder, spec: SequenceSpec = SequenceSpec(), progress: bool = True,
                   workers: int = 1, scheduler: str | None = None) -> Path:
    """Render `bodies` ({name: Body}) and write the RBOT layout under `root`.

    The trajectories depend only on spec.seed and the frame count (shared by all objects, as in
    RBOT); frames already on disk are skipped so that an interrupted run resumes, when the poses
    file on disk holds the same poses (else every frame of the variants written is rendered again),
    and frames beyond the new count are removed. workers=N renders the objects in N
    processes, scheduler='tcp://host:port' on a Dask cluster (rbot.bench.parallel; root must be
    writable at the same path by every worker); the frames are the same as a serial run's."""
    from .dataset import OCCLUDER_NAME, write_camera, write_poses
    from .parallel import check_execution

    check_execution(workers, scheduler)
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    cam = spec.intrinsics
    n_total = (spec.n_frames - 1) * spec.frame_step + 1
    max_d = max(b.diameter for b in bodies.values())
    traj = random_trajectory(n_total, seed=spec.seed, diameter=max_d, intrinsics=cam)[:: spec.frame_step]
    occ = occluder_trajectory(random_trajectory(n_total, seed=spec.seed, diameter=max_d, intrinsics=cam),
                              seed=spec.seed + 1)[:: spec.frame_step]
    restart = _other_poses(root / "poses_first.txt", traj)  # frames on disk are of other poses: render all again
    write_poses(root / "poses_first.txt", traj)
    write_poses(root / "poses_second.txt", occ)
    write_camera(root / "camera_calibration.txt", cam)
    occluder.mesh.copy().apply_scale(1000.0).export(root / f"{OCCLUDER_NAME}.obj")
    tasks = [_BodyRender(str(root.resolve()), name, body, occluder, spec, traj, occ, restart)
             for name, body in bodies.items()]
    run_renders(tasks, render_body, len(traj), progress, workers, scheduler, "render")
    return root


def run_renders(tasks, fn, n_frames: int, progress: bool, workers: int, scheduler, desc: str) -> None:
    """fn(task, on_frame) for every task (a body's frames), in this process or in workers
    (rbot.bench.parallel), with one progress bar over all frames."""
    from .parallel import run_tasks

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks) * n_frames, desc=desc, unit="frame")
    if workers == 1 and scheduler is None:
        for t in tasks:
            fn(t, None if bar is None else (lambda: bar.update(1)))
    else:
        run_tasks(tasks, workers, scheduler, on_done=None if bar is None else (lambda i, r: bar.update(n_frames)),
                  fn=fn)
    if bar is not None:
        bar.close()


@dataclass
class _BodyRender:
    """The frames of one object (a task of write_sequence)."""

    root: str
    name: str
    body: object
    occluder: object
    spec: SequenceSpec
    traj: np.ndarray
    occ: np.ndarray
    restart: bool = False  # the frames on disk are of other poses: none is kept


def _other_poses(path: Path, poses: np.ndarray) -> bool:
    """True unless `path` holds exactly `poses` (as write_poses writes them): the frames beside an
    RBOT pose file belong to its poses, so an interrupted run resumes only when they are the same."""
    from ..errors import DatasetError
    from .dataset import read_pose_rows

    if not path.is_file():
        return True
    try:
        rows, _ = read_pose_rows(path)
    except DatasetError:
        return True
    new = np.concatenate([poses[:, :3, :3].reshape(len(poses), 9), poses[:, :3, 3] / 0.001], axis=1)
    return rows.shape != new.shape or not np.array_equal(rows, new)


def frame_images(spec: SequenceSpec, i: int, background, r1, r2, pose, occ_pose, light) -> tuple[dict, dict]:
    """Frame i of every variant of spec: {variant: (H, W, 3) uint8 as written (after the camera blur)}
    and {variant: (H, W) float32 rendered depth (m, 0 where empty; the occluder's in d_occlusion)}.
    r1 renders the body, r2 the body and the occluder (None without d_occlusion); a renderer whose
    results have no depth (a stand-in that renders colour only) gives None depths."""
    import cv2

    out, depth = {}, {}
    if "a_regular" in spec.variants:
        res = r1.render([pose], _lighting("fixed", i, None), background, masks=False)
        out["a_regular"], depth["a_regular"] = res.rgb, getattr(res, "depth", None)
    if "b_dynamiclight" in spec.variants or "c_noisy" in spec.variants:
        res = r1.render([pose], _lighting("dynamic", i, light), background, masks=False)
        dyn, dyn_depth = res.rgb, getattr(res, "depth", None)
        out["b_dynamiclight"], depth["b_dynamiclight"] = dyn, dyn_depth
        if "c_noisy" in spec.variants:
            nrng = np.random.default_rng([spec.seed, 99, i])
            clean = dyn
            if spec.noise_order == "blur_then_noise" and spec.blur_sigma > 0:
                clean = cv2.GaussianBlur(dyn, (0, 0), spec.blur_sigma)
            noisy = clean.astype(np.float32) + nrng.normal(0, spec.noise_sigma, dyn.shape).astype(np.float32)
            out["c_noisy"], depth["c_noisy"] = np.clip(noisy, 0, 255).astype(np.uint8), dyn_depth
    if r2 is not None:
        res = r2.render([pose, occ_pose], _lighting("dynamic", i, light), background, masks=False)
        out["d_occlusion"], depth["d_occlusion"] = res.rgb, getattr(res, "depth", None)
    images = {}
    for v in spec.variants:
        img = out[v]
        if spec.blur_sigma > 0 and not (v == "c_noisy" and spec.noise_order == "blur_then_noise"):
            img = cv2.GaussianBlur(img, (0, 0), spec.blur_sigma)
        images[v] = img
    return images, {v: depth[v] for v in spec.variants}


def render_body(task: _BodyRender, on_frame=None) -> int:
    """Render and write every frame of one object in every variant of task.spec; returns the
    number of frames rendered (frames already on disk are skipped)."""
    from .dataset import write_frame
    from .render import Renderer

    spec, body, occluder, traj, occ, name = task.spec, task.body, task.occluder, task.traj, task.occ, task.name
    root, cam = Path(task.root), spec.intrinsics
    light = _dynamic_light_params(len(traj), spec.seed)
    d = root / name / "frames"
    d.mkdir(parents=True, exist_ok=True)
    for v in spec.variants:  # frames of an earlier rendering of other poses, or beyond the new count
        for f in d.glob(f"{v}*.png"):
            tail = f.name[len(v):-len(".png")]
            if tail.isascii() and tail.isdigit() and (task.restart or int(tail) >= len(traj)):
                f.unlink()
    body.mesh.copy().apply_scale(1000.0).export(root / name / f"{name}.obj")
    bg = MovingBackground(cam, len(traj), seed=spec.seed, photo=spec.photo_background)
    r1 = Renderer(cam, [body])
    r2 = Renderer(cam, [body, occluder]) if "d_occlusion" in spec.variants else None
    n_done = 0
    for i in range(len(traj)):
        paths = {v: d / f"{v}{i:04d}.png" for v in spec.variants}
        if all(p.exists() for p in paths.values()):
            if on_frame is not None:
                on_frame()
            continue
        images, _ = frame_images(spec, i, bg.frame(i), r1, r2, traj[i], occ[i], light)
        for v, p in paths.items():
            write_frame(p, images[v])
        n_done += 1
        if on_frame is not None:
            on_frame()
    r1.close()
    if r2 is not None:
        r2.close()
    return n_done
