"""RBOT dataset layout: reading and writing.

    <root>/camera_calibration.txt   header line, then fx fy cx cy [width height] (tab-separated;
                                    cx, cy in RBOT's convention: pixel centres at integer + 0.5)
    <root>/poses_first.txt          target trajectory: 12 columns r11..r33 tx ty tz, t in mm
    <root>/poses_second.txt         occluder trajectory
    <root>/<object>/<object>.obj    mesh in millimetres
    <root>/<object>/frames/<variant>NNNN.png
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .camera import Intrinsics
from .errors import DatasetError

VARIANTS = ("a_regular", "b_dynamiclight", "c_noisy", "d_occlusion")
RBOT_OBJECTS = ("ape", "bakingsoda", "benchviseblue", "broccolisoup", "cam", "can", "cat", "clown", "cube",
                "driller", "duck", "eggbox", "glue", "iron", "koalacandy", "lamp", "phone", "squirrel")
RBOT_IMAGE_SIZE = (640, 512)
OCCLUDER_NAME = "squirrel_small"


def read_poses(path, n_rows: int | None = None) -> np.ndarray:
    """(N, 4, 4) T_camera_body in metres from a 12-column pose file (header line optional).
    Lines that do not parse as 12 floats are skipped only if they come before the first pose."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"pose file not found: {path}")
    poses = []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split()
        try:
            vals = [float(x) for x in parts]
        except ValueError:
            if poses:
                raise DatasetError(f"{path}:{lineno}: malformed pose row {line[:60]!r}") from None
            continue  # header
        if len(vals) != 12:
            raise DatasetError(f"{path}:{lineno}: expected 12 numbers (r11..r33 tx ty tz), got {len(vals)}")
        if not np.all(np.isfinite(vals)):
            raise DatasetError(f"{path}:{lineno}: non-finite value in pose row")
        T = np.eye(4)
        T[:3, :3] = np.array(vals[:9]).reshape(3, 3)
        T[:3, 3] = np.array(vals[9:]) * 0.001
        err = np.abs(T[:3, :3].T @ T[:3, :3] - np.eye(3)).max()
        if err > 1e-3:
            raise DatasetError(f"{path}:{lineno}: rotation is not orthonormal (error {err:.1e})")
        poses.append(T)
    if n_rows is not None and len(poses) != n_rows:
        raise DatasetError(f"{path}: expected {n_rows} pose rows, found {len(poses)}")
    if not poses:
        raise DatasetError(f"{path}: no pose rows")
    return np.stack(poses)


def write_poses(path, poses: np.ndarray) -> None:
    """Write (N, 4, 4) poses (m) as RBOT rows with a header, translation in millimetres."""
    lines = ["r11\tr12\tr13\tr21\tr22\tr23\tr31\tr32\tr33\ttx\tty\ttz"]
    for T in poses:
        vals = list(T[:3, :3].reshape(-1)) + list(T[:3, 3] * 1000.0)
        lines.append("\t".join(f"{v:.9g}" for v in vals))
    Path(path).write_text("\n".join(lines) + "\n")


def read_camera(path) -> Intrinsics:
    """Intrinsics in rbot's convention (0.5 subtracted from RBOT's cx, cy)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"camera file not found: {path}")
    rows = []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        try:
            rows.append((lineno, [float(x) for x in line.split()]))
        except ValueError:
            continue
    rows = [r for r in rows if r[1]]
    if not rows:
        raise DatasetError(f"{path}: no numeric row (expected fx fy cx cy [width height])")
    lineno, v = rows[0]
    if len(v) < 4:
        raise DatasetError(f"{path}:{lineno}: expected fx fy cx cy [width height], got {len(v)} numbers")
    w, h = (int(v[4]), int(v[5])) if len(v) >= 6 else RBOT_IMAGE_SIZE
    try:
        return Intrinsics(v[0], v[1], v[2] - 0.5, v[3] - 0.5, w, h)
    except Exception as exc:
        raise DatasetError(f"{path}:{lineno}: {exc}") from exc


def write_camera(path, cam: Intrinsics) -> None:
    Path(path).write_text("fx\tfy\tcx\tcy\twidth\theight\n"
                          f"{cam.fx:.9g}\t{cam.fy:.9g}\t{cam.cx + 0.5:.9g}\t{cam.cy + 0.5:.9g}\t{cam.width}\t{cam.height}\n")


def read_frame(path, intrinsics: Intrinsics | None = None) -> np.ndarray:
    """(H, W, 3) uint8 RGB frame from a PNG/JPEG; checks its size against the intrinsics."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"frame not found: {path}")
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DatasetError(f"cannot decode image {path}")
    if intrinsics is not None and bgr.shape[:2] != intrinsics.shape:
        raise DatasetError(f"{path} is {bgr.shape[1]}x{bgr.shape[0]} but the camera file says "
                           f"{intrinsics.width}x{intrinsics.height}")
    return np.ascontiguousarray(bgr[..., ::-1])


def write_frame(path, rgb: np.ndarray) -> None:
    import cv2

    if not cv2.imwrite(str(path), np.ascontiguousarray(rgb[..., ::-1])):
        raise DatasetError(f"cannot write {path}")


class RbotDataset:
    """A dataset root in the RBOT layout (the real RBOT dataset or one rbot rendered)."""

    def __init__(self, root):
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetError(f"dataset root not found: {self.root}")
        self.camera = read_camera(self.root / "camera_calibration.txt")
        self.poses_first = read_poses(self.root / "poses_first.txt")
        self.n_frames = len(self.poses_first)
        second = self.root / "poses_second.txt"
        self.poses_second = read_poses(second, self.n_frames) if second.exists() else None

    @property
    def objects(self) -> list[str]:
        return sorted(p.name for p in self.root.iterdir() if (p / f"{p.name}.obj").is_file())

    def mesh_path(self, obj: str) -> Path:
        p = self.root / obj / f"{obj}.obj"
        if not p.is_file():
            raise DatasetError(f"mesh not found: {p}")
        return p

    def occluder_mesh_path(self) -> Path:
        p = self.root / f"{OCCLUDER_NAME}.obj"
        if not p.is_file():
            raise DatasetError(f"occluder mesh not found: {p}")
        return p

    def frame_path(self, obj: str, variant: str, i: int) -> Path:
        return self.root / obj / "frames" / f"{variant}{i:04d}.png"

    def frame(self, obj: str, variant: str, i: int) -> np.ndarray:
        if variant not in VARIANTS:
            raise DatasetError(f"unknown variant {variant!r}; use one of {VARIANTS}")
        return read_frame(self.frame_path(obj, variant, i), self.camera)

    def check_frames(self, obj: str, variant: str, frames=None) -> None:
        """Raise DatasetError naming the first missing frame."""
        for i in (range(self.n_frames) if frames is None else frames):
            if not self.frame_path(obj, variant, i).is_file():
                raise DatasetError(f"missing frame {self.frame_path(obj, variant, i)}")
