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
    """MP4 (mp4v) writer for RGB frames."""

    def __init__(self, path, width: int, height: int, fps: float = 30.0):
        import cv2

        self._w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
        if not self._w.isOpened():
            from .errors import InputError

            raise InputError(f"cannot open video writer for {path}")

    def write(self, rgb: np.ndarray):
        self._w.write(np.ascontiguousarray(rgb[..., ::-1]))

    def close(self):
        self._w.release()
