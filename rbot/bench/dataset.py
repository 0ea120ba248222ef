"""RBOT dataset layout: reading and writing, and the Dataset interface the BCOT and BOP readers share.

    <root>/camera_calibration.txt   header line, then fx fy cx cy k1 k2 p1 p2 (tab-separated; cx, cy
                                    in RBOT's convention: pixel centres at integer + 0.5; image size
                                    from the frames)
    <root>/poses_first.txt          target trajectory: 12 columns r11..r33 tx ty tz, t in mm
    <root>/poses_second.txt         occluder trajectory
    <root>/<object>/<object>.obj    mesh in millimetres
    <root>/<object>/frames/<variant>NNNN.png
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..camera import Intrinsics
from ..errors import DatasetError, InputError
from ..io import atomic_write_text, read_text, split_numbers

VARIANTS = ("a_regular", "b_dynamiclight", "c_noisy", "d_occlusion")
RBOT_OBJECTS = ("ape", "bakingsoda", "benchviseblue", "broccolisoup", "cam", "can", "cat", "clown", "cube",
                "driller", "duck", "eggbox", "glue", "iron", "koalacandy", "lamp", "phone", "squirrel")
RBOT_IMAGE_SIZE = (640, 512)
OCCLUDER_NAME = "squirrel_small"


def _text(path, what: str) -> str:
    return read_text(path, what, error=DatasetError)


def read_pose_rows(path, what: str = "pose") -> tuple[np.ndarray, list[int]]:
    """(N, 12) raw numbers of a 12-column pose file (r11..r33 tx ty tz, as written) and the line
    number of each row. Before the first row, header lines that do not parse are skipped; '#'
    starts a comment anywhere; separators are tabs, spaces, commas or semicolons; trailing
    separators are ignored."""
    path = Path(path)
    rows, linenos = [], []
    for lineno, line in enumerate(_text(path, what).splitlines(), 1):
        line = line.split("#", 1)[0]
        if not line.strip():
            continue
        vals = split_numbers(line)
        if vals is None:
            if rows:
                raise DatasetError(f"{path}:{lineno}: malformed pose row {line.strip()[:60]!r}") from None
            continue  # header
        if len(vals) != 12:
            raise DatasetError(f"{path}:{lineno}: expected 12 numbers (r11..r33 tx ty tz), got {len(vals)}")
        if not np.all(np.isfinite(vals)):
            raise DatasetError(f"{path}:{lineno}: non-finite value in pose row")
        rows.append(vals)
        linenos.append(lineno)
    if not rows:
        raise DatasetError(f"{path}: no pose rows (expected rows of 12 numbers r11..r33 tx ty tz)")
    return np.array(rows, dtype=np.float64), linenos


def poses_from_rows(path, rows: np.ndarray, linenos, unit_in_metres: float = 0.001) -> np.ndarray:
    """(N, 4, 4) T_camera_body in metres from raw rows (rotation row-major, translation in file
    units); rotations within geometry.ROTATION_TOLERANCE are projected to the nearest rotation;
    poses behind the camera or translations that look like metres in a millimetre file are refused."""
    from ..geometry import check_rotation

    n = len(rows)
    poses = np.tile(np.eye(4), (n, 1, 1))
    for k in range(n):
        try:
            poses[k, :3, :3] = check_rotation(rows[k, :9].reshape(3, 3), "rotation")
        except InputError as exc:
            raise DatasetError(f"{path}:{linenos[k]}: {exc}") from None
    poses[:, :3, 3] = rows[:, 9:] * unit_in_metres
    z = poses[:, 2, 3]
    if (z <= 0).any():
        k = int(np.argmax(z <= 0))
        raise DatasetError(f"{path}:{linenos[k]}: the body is behind the camera (tz = {rows[k, 11]:g}); pose rows "
                           "map body points into the camera frame (X_cam = R X_body + t, z forward)")
    if unit_in_metres == 0.001 and np.abs(rows[:, 9:]).max() < 20.0:
        raise DatasetError(f"{path}: every translation is under 20 in size (largest |t| = "
                           f"{np.abs(rows[:, 9:]).max():.3g}): they look like metres, but this format holds "
                           "millimetres; multiply them by 1000")
    return poses


def read_poses(path, n_rows: int | None = None) -> np.ndarray:
    """(N, 4, 4) T_camera_body in metres from an RBOT pose file (translation in mm, header optional)."""
    rows, linenos = read_pose_rows(path)
    if n_rows is not None and len(rows) != n_rows:
        raise DatasetError(f"{path}: expected {n_rows} pose rows, found {len(rows)}")
    return poses_from_rows(path, rows, linenos)


def exact(v) -> str:
    """The shortest decimal text that reads back to the same float64."""
    return repr(float(v))


def format_pose_rows(poses: np.ndarray, unit_in_metres: float = 0.001, sep: str = "\t") -> list[str]:
    """Rows r11..r33 tx ty tz of (N, 4, 4) poses (metres), translation in file units, exact."""
    return [sep.join([exact(v) for v in T[:3, :3].reshape(-1)] + [exact(v / unit_in_metres) for v in T[:3, 3]])
            for T in poses]


def write_poses(path, poses: np.ndarray) -> None:
    """Write (N, 4, 4) poses (m) as RBOT rows with a header, translation in millimetres (full
    precision: the rows read back to the same numbers)."""
    lines = ["r11\tr12\tr13\tr21\tr22\tr23\tr31\tr32\tr33\ttx\tty\ttz"] + format_pose_rows(poses)
    atomic_write_text(path, "\n".join(lines) + "\n")


RBOT_CAMERA_HEADER = "fx\tfy\tcx\tcy\tk1\tk2\tp1\tp2"


def read_camera(path, image_size: tuple[int, int] | None = None) -> Intrinsics:
    """Intrinsics in rbot's convention (0.5 subtracted from RBOT's cx, cy) from RBOT's
    camera_calibration.txt: a header line, then one row fx fy cx cy k1 k2 p1 p2 (OpenCV distortion).
    The image size is not in RBOT's file: it is `image_size` (width, height; the dataset reads it
    from the frames), else RBOT's 640x512. Files written by rbot before 0.2 (fx fy cx cy width
    height, with that header) are read too."""
    path = Path(path)
    header, row, lineno = [], None, 0
    for lineno, line in enumerate(_text(path, "camera").splitlines(), 1):  # noqa: B007 (lineno: the row's, below)
        line = line.split("#", 1)[0]
        if not line.strip():
            continue
        vals = split_numbers(line)
        if vals is None:
            header = line.lower().replace(",", " ").split()
            continue
        row = vals
        break
    if row is None:
        raise DatasetError(f"{path}: no numeric row (expected a header line, then fx fy cx cy k1 k2 p1 p2)")
    v = row
    if len(v) < 4:
        raise DatasetError(f"{path}:{lineno}: expected fx fy cx cy k1 k2 p1 p2, got {len(v)} numbers")
    size = image_size or RBOT_IMAGE_SIZE
    dist = ()
    if "width" in header and "height" in header:  # rbot's own older format
        iw, ih = header.index("width"), header.index("height")
        if max(iw, ih) >= len(v):
            raise DatasetError(f"{path}:{lineno}: the header names width and height but the row has {len(v)} numbers")
        size = (v[iw], v[ih])
    elif len(v) in (8, 9):
        dist = tuple(v[4:])
    elif len(v) != 4:
        raise DatasetError(f"{path}:{lineno}: expected fx fy cx cy k1 k2 p1 p2 (8 numbers), got {len(v)}")
    try:
        return Intrinsics(v[0], v[1], v[2] - 0.5, v[3] - 0.5, size[0], size[1], dist)
    except InputError as exc:
        raise DatasetError(f"{path}:{lineno}: {exc}") from None


def write_camera(path, cam: Intrinsics) -> None:
    """RBOT's camera_calibration.txt: header, then fx fy cx cy k1 k2 p1 p2 (cx, cy + 0.5)."""
    d = list(cam.distortion) + [0.0] * (4 - len(cam.distortion))
    if len(d) > 4 and any(d[4:]):
        raise InputError("RBOT's camera file holds k1 k2 p1 p2 only; this camera has higher-order distortion")
    vals = [cam.fx, cam.fy, cam.cx + 0.5, cam.cy + 0.5] + d[:4]
    atomic_write_text(path, RBOT_CAMERA_HEADER + "\n" + "\t".join(exact(x) for x in vals) + "\n")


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
    """Write an RGB frame (PNG/JPEG by suffix) through a temporary file renamed into place."""
    import cv2

    from ..safefile import atomic_path

    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), np.ascontiguousarray(rgb[..., ::-1])):
            raise DatasetError(f"cannot write {path}")


def check_root(root) -> Path:
    """root as a Path; DatasetError if it is missing or a file."""
    root = Path(root)
    if root.exists() and not root.is_dir():
        raise DatasetError(f"dataset root {root} is a file, not a folder; give the folder that holds the dataset")
    if not root.is_dir():
        raise DatasetError(f"dataset root not found: {root}")
    return root


class Dataset:
    """What the evaluation sees of every dataset layout: objects, variants_of(obj), camera_of(obj,
    variant), poses_of(obj, variant) ((N, 4, 4) metres), n_frames_of, frame(obj, variant, i) and
    frame_path, check_frames, has_depth(obj, variant), mesh_path(obj), mesh_unit (metres per mesh
    unit); poses_second is the occluder's trajectory where the layout has one (RBOT), else None."""

    format = ""
    mesh_unit = 0.001
    poses_second = None

    def __init__(self, root):
        self.root = check_root(root)

    def n_frames_of(self, obj: str, variant: str) -> int:
        return len(self.poses_of(obj, variant))

    def has_depth(self, obj: str, variant: str) -> bool:
        """True when the sequence has depth images (the BOP layout's depth/); a layout without depth: False."""
        return False

    def check_frames(self, obj: str, variant: str, frames=None) -> None:
        """Raise DatasetError naming the first missing frame."""
        for i in (range(self.n_frames_of(obj, variant)) if frames is None else frames):
            if not self.frame_path(obj, variant, i).is_file():
                raise DatasetError(f"missing frame {self.frame_path(obj, variant, i)}")


class RbotDataset(Dataset):
    """A dataset root in the RBOT layout (the real RBOT dataset or one rbot rendered)."""

    format = "rbot"

    def __init__(self, root):
        super().__init__(root)
        first = self.root / "poses_first.txt"
        if not first.is_file():
            raise DatasetError(f"{self.root} is not in the RBOT layout: {first.name} is missing")
        self.camera = read_camera(self.root / "camera_calibration.txt", self._image_size())
        rows, linenos = read_pose_rows(first)
        second = self.root / "poses_second.txt"
        self.poses_second = None
        if second.exists():
            rows2, linenos2 = read_pose_rows(second)
            if len(rows2) != len(rows):
                raise DatasetError(f"{first.name} has {len(rows)} pose rows but {second.name} has {len(rows2)}: both "
                                   f"need one row per frame; the shorter one is "
                                   f"{first if len(rows) < len(rows2) else second}")
            self.poses_second = poses_from_rows(second, rows2, linenos2)
        self.poses_first = poses_from_rows(first, rows, linenos)
        self.n_frames = len(self.poses_first)

    def _image_size(self):
        """(width, height) of the first frame found, or None (RBOT's files do not hold it)."""
        import cv2

        for d in sorted(self.root.iterdir()):
            frames = d / "frames"
            if frames.is_dir():
                for f in sorted(frames.glob("*0000.png")):
                    img = cv2.imread(str(f), cv2.IMREAD_UNCHANGED)
                    if img is not None:
                        return img.shape[1], img.shape[0]
        return None

    @property
    def objects(self) -> list[str]:
        return sorted(p.name for p in self.root.iterdir() if (p / f"{p.name}.obj").is_file())

    def variants_of(self, obj: str) -> list[str]:
        """The variants whose first frame is on disk (a download of the RBOT dataset may hold only some);
        all of them when the object has no frames at all (check_frames then names the missing frame)."""
        have = [v for v in VARIANTS if self.frame_path(obj, v, 0).is_file()]
        return have or list(VARIANTS)

    def camera_of(self, obj: str, variant: str) -> Intrinsics:
        return self.camera

    def poses_of(self, obj: str, variant: str) -> np.ndarray:
        return self.poses_first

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
