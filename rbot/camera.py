"""Pinhole camera in OpenCV axes (x right, y down, z forward).

Pixel (u, v) = (column, row); integer coordinates are pixel centres, so the pixel that
contains a float position (u, v) is (round(u), round(v)).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError


def _real(name: str, v) -> float:
    """v as a finite float, refusing bools, strings, None and non-finite values with InputError."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise InputError(f"Intrinsics.{name} must be a number, got {v!r} ({type(v).__name__})")
    v = float(v)
    if not np.isfinite(v):
        raise InputError(f"Intrinsics.{name} must be finite, got {v}")
    return v


#: Largest image width or height (px) an Intrinsics takes.
MAX_IMAGE_SIDE = 1_000_000
#: A distortion must map at least this fraction of the undistorted image inside the raw frame.
MIN_FRACTION_INSIDE = 0.5

#: Names of OpenCV's distortion coefficients, in OpenCV's order (4, 5, 8, 12 or 14 are accepted).
DISTORTION_NAMES = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")


@dataclass(frozen=True)
class Intrinsics:
    """Focal lengths fx, fy and principal point cx, cy in pixels; image width x height;
    distortion: OpenCV coefficients (k1, k2, p1, p2[, k3[, k4, k5, k6]]) of the raw frames, or ()
    for none.  With distortion, the tracker undistorts each frame (rbot.undistort) and works on
    the undistorted image, whose camera is `pinhole()` (the same fx, fy, cx, cy, no distortion)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    distortion: tuple = ()

    def __post_init__(self):
        for name in ("fx", "fy", "cx", "cy"):
            object.__setattr__(self, name, _real(name, getattr(self, name)))
        if self.fx <= 0 or self.fy <= 0:
            raise InputError(f"Intrinsics focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        for name in ("width", "height"):
            v = _real(name, getattr(self, name))
            if int(v) != v or v <= 0:
                raise InputError(f"Intrinsics.{name} must be a positive integer, got {v}")
            if v > MAX_IMAGE_SIDE:
                raise InputError(f"Intrinsics.{name} is {v:g} px; rbot takes images up to {MAX_IMAGE_SIDE} px a side")
            object.__setattr__(self, name, int(v))
        d = self.distortion
        if d is None:
            d = ()
        if isinstance(d, np.ndarray):
            d = d.reshape(-1).tolist()
        if not isinstance(d, (list, tuple)):
            raise InputError(f"Intrinsics.distortion must be a sequence of OpenCV coefficients, got {d!r}")
        d = tuple(_real(f"distortion[{k}]", x) for k, x in enumerate(d))
        if d and len(d) not in (4, 5, 8, 12, 14):
            raise InputError(f"Intrinsics.distortion has {len(d)} coefficients; OpenCV takes 4, 5, 8, 12 or 14 "
                             "(k1 k2 p1 p2 [k3 [k4 k5 k6 ...]])")
        if d and not any(d):
            d = ()  # all zeros: a pinhole camera
        object.__setattr__(self, "distortion", d)
        if d:
            inside = self._fraction_seen_through_distortion()
            if inside < MIN_FRACTION_INSIDE:
                raise InputError(
                    f"Intrinsics.distortion {list(d)} maps {100 * (1 - inside):.0f} % of the undistorted image "
                    "outside the raw frame (it would be black): the coefficients are implausible for this camera; "
                    "check their order (k1 k2 p1 p2 [k3 ...]) and that they were calibrated for this image size")

    def _fraction_seen_through_distortion(self) -> float:
        """Fraction of a grid over the undistorted image whose raw-frame position (the distortion model
        applied, as the undistortion maps do) lies inside the raw frame."""
        import cv2

        u, v = np.meshgrid(np.linspace(0, self.width - 1, 17), np.linspace(0, self.height - 1, 17))
        rays = np.stack([(u.ravel() - self.cx) / self.fx, (v.ravel() - self.cy) / self.fy, np.ones(u.size)], axis=1)
        with np.errstate(all="ignore"):
            uv, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), self.K, np.asarray(self.distortion, np.float64))
        uv = uv.reshape(-1, 2)
        ok = (np.isfinite(uv).all(axis=1) & (uv[:, 0] >= -0.5) & (uv[:, 0] <= self.width - 0.5)
              & (uv[:, 1] >= -0.5) & (uv[:, 1] <= self.height - 0.5))
        return float(ok.mean())

    @property
    def has_distortion(self) -> bool:
        return bool(self.distortion)

    def pinhole(self) -> "Intrinsics":
        """The camera of the undistorted frames: the same K and size, no distortion."""
        return Intrinsics(self.fx, self.fy, self.cx, self.cy, self.width, self.height)

    @property
    def K(self) -> np.ndarray:
        """3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_K(cls, K, width: int, height: int, distortion=()) -> "Intrinsics":
        """From a 3x3 camera matrix (or its 9 numbers row-major); K must have no skew."""
        try:
            K = np.asarray(K, dtype=np.float64)
        except (TypeError, ValueError):
            raise InputError(f"K must be 3x3 numbers, got {K!r}") from None
        if K.size == 9:
            K = K.reshape(3, 3)
        if K.shape != (3, 3):
            raise InputError(f"K must be 3x3, got shape {K.shape}")
        if not np.all(np.isfinite(K)):
            raise InputError("K contains NaN or infinite values")
        if abs(K[0, 1]) > 1e-9 * abs(K[0, 0]) or np.abs(K[2] - [0, 0, 1]).max() > 1e-9 or abs(K[1, 0]) > 0:
            raise InputError(f"K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew), got {K.tolist()}")
        return cls(K[0, 0], K[1, 1], K[0, 2], K[1, 2], width, height, distortion)

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width), as numpy image shapes are ordered."""
        return (self.height, self.width)

    def scaled(self, factor: float) -> "Intrinsics":
        """Intrinsics of the image resized by `factor` (pixel-centre convention kept)."""
        ok = not isinstance(factor, (bool, np.bool_)) and isinstance(factor, (int, float, np.integer, np.floating))
        if not ok or not np.isfinite(factor) or factor <= 0:
            raise InputError(f"Intrinsics.scaled: factor must be a positive finite number, got {factor!r}")
        w, h = round(self.width * factor), round(self.height * factor)
        if min(w, h) < 1:
            raise InputError(f"Intrinsics.scaled: factor {factor:g} leaves {w} x {h} px of a {self.width} x "
                             f"{self.height} image; use a factor of at least {1 / min(self.width, self.height):.3g}")
        sx, sy = w / self.width, h / self.height
        return Intrinsics(self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                          (self.cy + 0.5) * sy - 0.5, w, h, self.distortion)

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
        d = {k: getattr(self, k) for k in ("fx", "fy", "cx", "cy", "width", "height")}
        if self.distortion:
            d["distortion"] = list(self.distortion)
        return d


#: RBOT's camera in rbot's convention (the dataset's cx, cy minus 0.5: pixel centres at integers).
RBOT_INTRINSICS = Intrinsics(fx=650.048, fy=647.183, cx=324.328 - 0.5, cy=257.323 - 0.5, width=640, height=512)
