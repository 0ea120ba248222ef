"""BCOT dataset layout (Li et al., CVPR 2022): reading and writing.

    <root>/<scene>/K.txt             the 9 numbers of K row-major, whitespace-separated, on one line
                                     or on three; pixel centres at integers (used as written)
    <root>/<scene>/<object>/NNNN.png frames numbered from 0000
    <root>/<scene>/<object>/pose.txt one row per frame: r11..r33 tx ty tz (t in mm), no header;
                                     rows may end with a trailing tab
    <root>/models/<object>.obj       mesh in millimetres

In rbot's evaluation an object is a BCOT object and its "variants" are the scenes it appears in.
"""
from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np

from ..camera import Intrinsics
from ..errors import DatasetError, InputError
from ..io import split_numbers
from .dataset import Dataset, _text, exact, format_pose_rows, poses_from_rows, read_frame, read_pose_rows

_FRAME = re.compile(r"^(\d+)\.(png|jpg|jpeg)$", re.IGNORECASE)


def read_K(path) -> np.ndarray:
    """3x3 K from BCOT's K.txt (9 numbers, any whitespace)."""
    vals = []
    for lineno, line in enumerate(_text(path, "camera").splitlines(), 1):
        line = line.split("#", 1)[0]
        if not line.strip():
            continue
        v = split_numbers(line)
        if v is None:
            raise DatasetError(f"{path}:{lineno}: expected numbers of K, got {line.strip()[:60]!r}")
        vals += v
    if len(vals) != 9:
        raise DatasetError(f"{path}: expected the 9 numbers of K (row-major), got {len(vals)}")
    return np.array(vals, dtype=np.float64).reshape(3, 3)


def write_K(path, cam: Intrinsics) -> None:
    from ..io import atomic_write_text

    K = cam.K
    atomic_write_text(path, "\n".join(" ".join(exact(x) for x in row) for row in K) + "\n")


class BcotDataset(Dataset):
    """A dataset root in the BCOT layout."""

    format = "bcot"

    def __init__(self, root):
        super().__init__(root)
        self.scenes = sorted(d.name for d in self.root.iterdir() if (d / "K.txt").is_file())
        if not self.scenes:
            raise DatasetError(f"{self.root} is not in the BCOT layout: no <scene>/K.txt")
        self._seq = {}  # (object, scene) -> folder
        for sc in self.scenes:
            for d in sorted((self.root / sc).iterdir()):
                if d.is_dir() and (d / "pose.txt").is_file():
                    self._seq[(d.name, sc)] = d
        self._cams, self._poses, self._frames = {}, {}, {}

    @property
    def objects(self) -> list[str]:
        return sorted({o for o, _ in self._seq})

    def variants_of(self, obj: str) -> list[str]:
        return [sc for o, sc in sorted(self._seq, key=lambda k: k[1]) if o == obj]

    def _folder(self, obj, scene) -> Path:
        if (obj, scene) not in self._seq:
            raise DatasetError(f"no sequence of {obj!r} in scene {scene!r} under {self.root} "
                               f"(scenes with it: {self.variants_of(obj)})")
        return self._seq[(obj, scene)]

    def _frame_files(self, obj, scene) -> dict:
        key = (obj, scene)
        if key not in self._frames:
            files = {}
            for f in sorted(self._folder(obj, scene).iterdir()):
                m = _FRAME.match(f.name)
                if m:
                    i = int(m.group(1))
                    if i in files:
                        raise DatasetError(f"{files[i]} and {f.name} are both frame {i}: remove one of them")
                    files[i] = f
            self._frames[key] = files
        return self._frames[key]

    def camera_of(self, obj: str, scene: str) -> Intrinsics:
        if scene not in self._cams:
            K = read_K(self.root / scene / "K.txt")
            files = self._frame_files(obj, scene)
            if not files:
                raise DatasetError(f"no frames (NNNN.png) in {self._folder(obj, scene)}")
            import cv2

            img = cv2.imread(str(files[min(files)]), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise DatasetError(f"cannot decode image {files[min(files)]}")
            try:
                self._cams[scene] = Intrinsics.from_K(K, img.shape[1], img.shape[0])
            except InputError as exc:
                raise DatasetError(f"{self.root / scene / 'K.txt'}: {exc}") from None
        return self._cams[scene]

    def poses_of(self, obj: str, scene: str) -> np.ndarray:
        key = (obj, scene)
        if key not in self._poses:
            path = self._folder(obj, scene) / "pose.txt"
            rows, linenos = read_pose_rows(path)
            n_frames = len(self._frame_files(obj, scene))
            if n_frames and len(rows) != n_frames:
                raise DatasetError(f"{path} has {len(rows)} rows but {path.parent} holds {n_frames} frames: "
                                   "pose.txt needs one row per frame")
            self._poses[key] = poses_from_rows(path, rows, linenos)
        return self._poses[key]

    def mesh_path(self, obj: str) -> Path:
        p = self.root / "models" / f"{obj}.obj"
        if not p.is_file():
            raise DatasetError(f"mesh not found: {p}")
        return p

    def frame_path(self, obj: str, scene: str, i: int) -> Path:
        f = self._frame_files(obj, scene).get(i)
        return f if f is not None else self._folder(obj, scene) / f"{i:04d}.png"

    def frame(self, obj: str, scene: str, i: int) -> np.ndarray:
        return read_frame(self.frame_path(obj, scene, i), self.camera_of(obj, scene))


def write_bcot_sequence(root, scene: str, obj: str, camera: Intrinsics, poses: np.ndarray, frame_files,
                        mesh_file=None) -> Path:
    """Write one BCOT sequence: K.txt (if the scene has none), NNNN.png (copied from frame_files),
    pose.txt (exact numbers, tab-separated, a trailing tab as BCOT's files have), models/<obj>.obj
    (copied from mesh_file, which must be in millimetres)."""
    from ..io import atomic_write_text

    root = Path(root)
    folder = root / scene / obj
    folder.mkdir(parents=True, exist_ok=True)
    if not (root / scene / "K.txt").exists():
        write_K(root / scene / "K.txt", camera)
    for i, f in enumerate(frame_files):
        shutil.copyfile(f, folder / f"{i:04d}.png")
    atomic_write_text(folder / "pose.txt", "".join(r + "\t\n" for r in format_pose_rows(poses)))
    if mesh_file is not None:
        (root / "models").mkdir(exist_ok=True)
        shutil.copyfile(mesh_file, root / "models" / f"{obj}.obj")
    return folder
