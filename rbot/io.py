"""User-facing files: camera (JSON or flat YAML), initial poses (JSON or text), pose logs (JSON lines),
and frame sources (video file, image folder, live camera)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .body import parse_unit
from .camera import Intrinsics
from .errors import InputError
from .geometry import check_pose

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}


def _read_mapping(path: Path) -> dict:
    text = path.read_text()
    if path.suffix.lower() == ".json" or text.lstrip().startswith("{"):
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: invalid JSON ({exc})") from None
    out = {}
    for lineno, line in enumerate(text.splitlines(), 1):  # flat YAML: "key: value"
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if ":" not in line:
            raise InputError(f"{path}:{lineno}: expected 'key: value', got {line!r}")
        k, v = line.split(":", 1)
        v = v.strip()
        try:
            out[k.strip()] = json.loads(v) if v[:1] in "[{" else float(v) if v else v
        except (ValueError, json.JSONDecodeError):
            out[k.strip()] = v
    return out


def read_camera_file(path) -> Intrinsics:
    """Camera file with fx, fy, cx, cy, width, height (pixel centres at integers, OpenCV axes)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"camera file not found: {path}")
    d = _read_mapping(path)
    missing = [k for k in ("fx", "fy", "cx", "cy", "width", "height") if k not in d]
    if missing:
        raise InputError(f"{path}: missing {missing}; a camera file needs fx, fy, cx, cy, width, height")
    try:
        return Intrinsics(float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]), d["width"], d["height"])
    except (TypeError, ValueError) as exc:
        raise InputError(f"{path}: {exc}") from None


def write_camera_file(path, cam: Intrinsics) -> None:
    Path(path).write_text(json.dumps(cam.to_dict(), indent=1) + "\n")


def read_pose_file(path, unit="m") -> np.ndarray:
    """4x4 T_camera_body (metres) from JSON {"T_camera_body": 4x4 or 12 numbers, "unit": "mm"} or a
    text file of 16 (4x4 row-major) or 12 (r11..r33 tx ty tz) numbers in `unit`."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"pose file not found: {path}")
    text = path.read_text()
    if path.suffix.lower() == ".json" or text.lstrip().startswith("{"):
        d = _read_mapping(path)
        if "T_camera_body" not in d:
            raise InputError(f"{path}: JSON pose files need a 'T_camera_body' entry")
        vals = np.asarray(d["T_camera_body"], dtype=np.float64).reshape(-1)
        unit = d.get("unit", unit)
    else:
        try:
            vals = np.array([float(x) for x in text.replace(",", " ").split()])
        except ValueError:
            raise InputError(f"{path}: a text pose file holds 12 or 16 numbers") from None
    scale = parse_unit(unit)
    if vals.size == 16:
        T = vals.reshape(4, 4).copy()
    elif vals.size == 12:
        T = np.eye(4)
        T[:3, :3] = vals[:9].reshape(3, 3)
        T[:3, 3] = vals[9:]
    else:
        raise InputError(f"{path}: expected 12 or 16 numbers, got {vals.size}")
    T[:3, 3] *= scale
    T = check_pose(T, f"pose in {path}")
    if T[2, 3] <= 0:
        raise InputError(f"{path}: the body is behind the camera (z = {T[2, 3]:.3f} m)")
    if T[2, 3] > 50:
        raise InputError(f"{path}: the body is {T[2, 3]:.0f} m away; is the translation in millimetres? "
                         "pass --pose-unit mm")
    return T


def write_pose_file(path, T: np.ndarray) -> None:
    Path(path).write_text(json.dumps({"T_camera_body": np.asarray(T).tolist(), "unit": "m"}) + "\n")


class FrameSource:
    """Iterates RGB uint8 frames from a video file, a folder of images (sorted by name) or a live
    camera index."""

    def __init__(self, source, camera_index: int | None = None):
        import cv2

        self._cap = None
        self._files = None
        if camera_index is not None:
            self._cap = cv2.VideoCapture(int(camera_index))
            if not self._cap.isOpened():
                raise InputError(f"cannot open camera {camera_index}")
            self.name = f"camera {camera_index}"
            return
        p = Path(source)
        if p.is_dir():
            self._files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
            if not self._files:
                raise InputError(f"no images ({', '.join(sorted(IMAGE_SUFFIXES))}) in {p}")
        elif p.is_file():
            self._cap = cv2.VideoCapture(str(p))
            if not self._cap.isOpened():
                raise InputError(f"cannot open video {p} (unsupported codec or not a video)")
        else:
            raise InputError(f"no such video file or image folder: {p}")
        self.name = str(p)

    def __len__(self):
        import cv2

        if self._files is not None:
            return len(self._files)
        n = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        return n if n > 0 else 0

    @property
    def fps(self) -> float:
        import cv2

        if self._cap is not None:
            f = self._cap.get(cv2.CAP_PROP_FPS)
            if f and f > 0:
                return float(f)
        return 30.0

    def __iter__(self):
        import cv2

        if self._files is not None:
            for f in self._files:
                img = cv2.imread(str(f), cv2.IMREAD_COLOR)
                if img is None:
                    raise InputError(f"cannot decode image {f}")
                yield np.ascontiguousarray(img[..., ::-1])
        else:
            while True:
                ok, img = self._cap.read()
                if not ok:
                    break
                yield np.ascontiguousarray(img[..., ::-1])
            self._cap.release()
