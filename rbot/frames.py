"""Frame sources: a video file, a folder of images or a live camera, as RGB uint8 frames."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import InputError
from .safefile import natural_key

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}


class FrameSource:
    """Iterates RGB uint8 frames from a video file, a folder of images (in natural order: 2.png
    before 10.png) or a live camera index. A video that stops decoding early raises InputError."""

    def __init__(self, source, camera_index: int | None = None):
        import cv2

        self._cap = None
        self._files = None
        self._path = None
        if camera_index is not None:
            self._cap = cv2.VideoCapture(int(camera_index))
            if not self._cap.isOpened():
                raise InputError(f"cannot open camera {camera_index}")
            self.name = f"camera {camera_index}"
            return
        p = Path(source)
        if p.is_dir():
            self._files = sorted((f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES), key=natural_key)
            if not self._files:
                raise InputError(f"no images ({', '.join(sorted(IMAGE_SUFFIXES))}) in {p}")
        elif p.is_file():
            self._path = p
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
                    raise InputError(f"cannot decode image {f} (damaged, or not an image)")
                yield np.ascontiguousarray(img[..., ::-1])
        else:
            expected = len(self) if self._path is not None else 0
            n = 0
            while True:
                ok, img = self._cap.read()
                if not ok:
                    break
                n += 1
                yield np.ascontiguousarray(img[..., ::-1])
            self._cap.release()
            # containers may misreport their frame count by a few frames; a damaged file stops far short
            if self._path is not None and (n == 0 or (expected > 1 and n < 0.9 * expected - 1)):
                raise InputError(f"video {self._path} stopped decoding after {n} of {expected} frames: the file is "
                                 "damaged or truncated (re-encode it, e.g. ffmpeg -i in.mp4 out.mp4)")
