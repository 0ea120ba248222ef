"""Pinhole camera in OpenCV axes (x right, y down, z forward).

Pixel (u, v) = (column, row); integer coordinates are pixel centres, so the pixel that
contains a float position (u, v) is (round(u), round(v)).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError


@dataclass(frozen=True)
class Intrinsics:
    """Focal lengths fx, fy and principal point cx, cy in pixels; image width x height."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self):
        for name in ("fx", "fy", "cx", "cy"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise InputError(f"Intrinsics.{name} must be finite, got {v}")
        if self.fx <= 0 or self.fy <= 0:
            raise InputError(f"Intrinsics focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        for name in ("width", "height"):
            v = getattr(self, name)
            if int(v) != v or v <= 0:
                raise InputError(f"Intrinsics.{name} must be a positive integer, got {v}")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        for name in ("fx", "fy", "cx", "cy"):
            object.__setattr__(self, name, float(getattr(self, name)))

    @property
    def K(self) -> np.ndarray:
        """3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_K(cls, K, width: int, height: int) -> "Intrinsics":
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3):
            raise InputError(f"K must be 3x3, got shape {K.shape}")
        return cls(K[0, 0], K[1, 1], K[0, 2], K[1, 2], width, height)

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width), as numpy image shapes are ordered."""
        return (self.height, self.width)

    def scaled(self, factor: float) -> "Intrinsics":
        """Intrinsics of the image resized by `factor` (pixel-centre convention kept)."""
        w, h = round(self.width * factor), round(self.height * factor)
        sx, sy = w / self.width, h / self.height
        return Intrinsics(self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                          (self.cy + 0.5) * sy - 0.5, w, h)

    def project(self, points_in_camera: np.ndarray) -> np.ndarray:
        """(N, 3) camera-frame points (z > 0) -> (N, 2) pixel coordinates (u, v)."""
        p = np.asarray(points_in_camera, dtype=np.float64)
        z = p[..., 2]
        return np.stack([self.fx * p[..., 0] / z + self.cx, self.fy * p[..., 1] / z + self.cy], axis=-1)

    def project_jacobian(self, points_in_camera: np.ndarray) -> np.ndarray:
        """(N, 3) points -> (N, 2, 3) derivative of (u, v) with respect to (x, y, z)."""
        p = np.asarray(points_in_camera, dtype=np.float64)
        x, y, z = p[..., 0], p[..., 1], p[..., 2]
        J = np.zeros(p.shape[:-1] + (2, 3))
        J[..., 0, 0] = self.fx / z
        J[..., 0, 2] = -self.fx * x / (z * z)
        J[..., 1, 1] = self.fy / z
        J[..., 1, 2] = -self.fy * y / (z * z)
        return J

    def unproject(self, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """(N, 2) pixels and (N,) depths in metres -> (N, 3) camera-frame points."""
        uv = np.asarray(uv, dtype=np.float64)
        d = np.asarray(depth, dtype=np.float64)
        return np.stack([(uv[..., 0] - self.cx) / self.fx * d, (uv[..., 1] - self.cy) / self.fy * d, d], axis=-1)

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("fx", "fy", "cx", "cy", "width", "height")}


#: RBOT's camera in rbot's convention (the dataset's cx, cy minus 0.5: pixel centres at integers).
RBOT_INTRINSICS = Intrinsics(fx=650.048, fy=647.183, cx=324.328 - 0.5, cy=257.323 - 0.5, width=640, height=512)
