"""Drawing the tracked contour on frames (OpenCV), image strips and videos."""
from __future__ import annotations

import numpy as np


def confidence_color(confidence: float) -> tuple:
    """RGB from red (0) through yellow to green (1)."""
    c = float(np.clip(confidence, 0.0, 1.0))
    return (int(255 * min(1.0, 2 * (1 - c))), int(255 * min(1.0, 2 * c)), 0)


def draw_contour(frame: np.ndarray, templates, T_camera_body: np.ndarray, intrinsics, color=(0, 255, 0),
                 thickness: int = 2, n_points: int | None = None) -> np.ndarray:
    """Copy of an RGB frame with the predicted contour drawn: a short tangent stroke at every
    template contour point of the closest view at T_camera_body."""
    import cv2

    out = np.ascontiguousarray(frame.copy())
    v = templates.closest_view(T_camera_body)
    n = n_points or templates.n_points
    R, t = T_camera_body[:3, :3], T_camera_body[:3, 3]
    X = templates.centers[v, :n].astype(np.float64) @ R.T + t
    if (X[:, 2] <= 1e-3).any():
        return out
    uv = intrinsics.project(X)
    nrm = templates.normals[v, :n].astype(np.float64) @ R.T
    tan = np.column_stack([-nrm[:, 1], nrm[:, 0]])
    tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-9)
    half = 4.0
    for p, d in zip(uv, tan):
        a = p - half * d
        b = p + half * d
        cv2.line(out, (int(round(a[0] * 16)), int(round(a[1] * 16))), (int(round(b[0] * 16)), int(round(b[1] * 16))),
                 color, thickness, cv2.LINE_AA, shift=4)
    return out


def label(frame: np.ndarray, text: str, color=(255, 255, 255)) -> np.ndarray:
    import cv2

    out = np.ascontiguousarray(frame.copy())
    cv2.putText(out, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(out, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, color, 1, cv2.LINE_AA)
    return out


def image_strip(frames, columns: int = 4, width: int = 320) -> np.ndarray:
    """Tile RGB frames (resized to `width`) into a grid image."""
    import cv2

    frames = list(frames)
    h0, w0 = frames[0].shape[:2]
    height = int(round(h0 * width / w0))
    tiles = [cv2.resize(f, (width, height), interpolation=cv2.INTER_AREA) for f in frames]
    while len(tiles) % columns:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.hstack(tiles[i:i + columns]) for i in range(0, len(tiles), columns)]
    return np.vstack(rows)


class VideoWriter:
    """MP4 (mp4v) writer for RGB frames. The video is written to a temporary file beside `path`
    and renamed onto `path` by close(); abort() (or close after an error) leaves `path` untouched."""

    def __init__(self, path, width: int, height: int, fps: float = 30.0):
        from pathlib import Path

        import cv2

        from .safefile import temp_beside

        self.path = Path(path)
        self._tmp = temp_beside(self.path, self.path.suffix or ".mp4")
        self._w = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
        if not self._w.isOpened():
            from .errors import InputError

            self._tmp.unlink(missing_ok=True)
            raise InputError(f"cannot open a video writer for {path} (use a .mp4 or .avi name)")

    def write(self, rgb: np.ndarray):
        self._w.write(np.ascontiguousarray(rgb[..., ::-1]))

    def close(self):
        """Finish the video and move it onto its path."""
        from .safefile import replace_into

        self._w.release()
        if self._tmp is not None:
            replace_into(self._tmp, self.path)
            self._tmp = None

    def abort(self):
        """Drop the partial video; the file at `path` (if any) stays as it was."""
        self._w.release()
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
