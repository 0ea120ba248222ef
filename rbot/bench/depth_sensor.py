"""A structured-light depth sensor model: what a RealSense-like camera would measure of a rendered depth image.

A renderer's depth is perfect; a real sensor's is not, and a depth method tested on perfect depth
looks better than it is. `simulate_depth` turns a rendered (H, W) float32 depth in metres (0 or
inf: no surface) into a measurement, float32 metres with NaN where the sensor gives no return:

1. no return at depth discontinuities: a pixel within w px of a surface nearer than itself by more
   than `edge_jump_m` (the far side of an edge, where the projected pattern is shadowed and the
   sensors lose the match); w is 1, 2 or 3 px, drawn per 8x8-px cell, so the band's width varies
   along the edge;
2. no return at grazing angles: the surface normal (from the depth gradients, the smaller one-sided
   difference so that an edge does not tilt the surface beside it) more than `grazing_deg` from the
   line of sight;
3. lateral jitter: the image (with the holes of 1 and 2) is resampled at coordinates moved by
   round(N(0, lateral_jitter_px)) px per pixel and axis, nearest neighbour (a measured point belongs
   to a nearby pixel's surface; with 0.5 px, 32 % of the pixels take a neighbour's value per axis);
4. axial noise N(0, sigma(z)), sigma(z) = sigma_base_m + sigma_quad_m * (z - sigma_z0_m)^2 / m^2
   (1.2 mm + 1.9 mm x (z - 0.4 m)^2: structured-light figures, ~1.2 mm at 0.5 m, ~1.9 mm at 1 m);
5. quantisation to `quantisation_m` (1 mm, as a RealSense writes by default);
6. random dropouts: each pixel lost with probability `dropout` (a few per cent);
7. no return beyond `max_range_m`.

The randomness comes from one numpy Generator: the same seed gives the same measurement. noise="none"
gives the clean depth (0 / inf -> NaN) and nothing else. Vectorised numpy and OpenCV: ~20 ms for
640x512 on one (shared) core.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..camera import Intrinsics
from ..errors import InputError

NOISE_MODELS = ("realsense", "none")


@dataclass(frozen=True)
class DepthSensorModel:
    """The parameters of simulate_depth (metres, pixels, degrees); the defaults are a structured-light
    sensor at VGA resolution."""

    sigma_base_m: float = 0.0012
    sigma_quad_m: float = 0.0019
    sigma_z0_m: float = 0.4
    lateral_jitter_px: float = 0.5
    quantisation_m: float = 0.001
    edge_jump_m: float = 0.03
    edge_band_px: tuple = (1, 3)
    edge_cell_px: int = 8
    grazing_deg: float = 75.0
    dropout: float = 0.03
    max_range_m: float = 6.0

    def sigma(self, z):
        """Axial noise standard deviation (m) at depth z (m)."""
        return self.sigma_base_m + self.sigma_quad_m * (np.asarray(z) - self.sigma_z0_m) ** 2


REALSENSE = DepthSensorModel()


def _clean(depth) -> np.ndarray:
    """float32 copy of a rendered depth with +inf where there is no surface (0, inf, NaN, negative)."""
    d = np.asarray(depth)
    if d.ndim != 2 or d.size == 0:
        raise InputError(f"a depth image must be (H, W), got shape {d.shape}")
    z = d.astype(np.float32, copy=True)
    with np.errstate(invalid="ignore"):
        z[~(z > 0)] = np.inf
    return z


def _edge_band(z: np.ndarray, model: DepthSensorModel, rng) -> np.ndarray:
    """True where a surface nearer by more than edge_jump_m lies within the pixel's band width
    (z: +inf where there is no surface, farther than everything)."""
    import cv2

    H, W = z.shape
    lo, hi = int(model.edge_band_px[0]), int(model.edge_band_px[1])
    cell = max(int(model.edge_cell_px), 1)
    widths = rng.integers(lo, hi + 1, size=(-(-H // cell), -(-W // cell)), dtype=np.uint8)
    nearest = None
    for w in range(hi, lo - 1, -1):  # the nearest depth within w px, w the pixel's band width
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE if w > 1 else cv2.MORPH_CROSS, (2 * w + 1, 2 * w + 1))
        e = cv2.erode(z, k, borderType=cv2.BORDER_REPLICATE)
        if nearest is None:
            nearest = e
        else:
            m = cv2.resize((widths == w).view(np.uint8), (widths.shape[1] * cell, widths.shape[0] * cell),
                           interpolation=cv2.INTER_NEAREST)[:H, :W]
            np.copyto(nearest, e, where=m.view(bool))
    nearest += np.float32(model.edge_jump_m)
    return z > nearest


def _slope(z: np.ndarray, axis: int) -> np.ndarray:
    """dz per pixel along `axis`: of the two one-sided differences the smaller (a neighbour across
    an edge does not tilt the surface); NaN or inf beside pixels without a surface."""
    with np.errstate(invalid="ignore"):
        d = np.diff(z, axis=axis)  # inf - inf: NaN
    ad = np.abs(d)
    out = np.empty_like(z)
    if axis == 1:
        out[:, 1:-1] = np.where(ad[:, 1:] < ad[:, :-1], d[:, 1:], d[:, :-1])
        out[:, 0], out[:, -1] = d[:, 0], d[:, -1]
    else:
        out[1:-1] = np.where(ad[1:] < ad[:-1], d[1:], d[:-1])
        out[0], out[-1] = d[0], d[-1]
    return out


def _grazing(z: np.ndarray, cam: Intrinsics, model: DepthSensorModel) -> np.ndarray:
    """True where the surface normal is more than grazing_deg from the line of sight.

    With P = z r, r = ((u - cx) / fx, (v - cy) / fy, 1), the normal dP/du x dP/dv is parallel to
    n = (-fx z_u, -fy z_v, fx z_u r_x + fy z_v r_y + z), and n . r = z: cos = z / (|n| |r|)."""
    H, W = z.shape
    a, b = _slope(z, 1) * np.float32(cam.fx), _slope(z, 0) * np.float32(cam.fy)
    rx = ((np.arange(W, dtype=np.float32) - np.float32(cam.cx)) / np.float32(cam.fx))[None, :]
    ry = ((np.arange(H, dtype=np.float32) - np.float32(cam.cy)) / np.float32(cam.fy))[:, None]
    nz = a * rx
    nz += b * ry
    nz += z
    n2 = a * a
    n2 += b * b
    n2 += nz * nz
    n2 *= rx * rx + ry * ry + np.float32(1.0)
    c = np.float32(np.cos(np.radians(model.grazing_deg)))
    with np.errstate(invalid="ignore"):
        return z * z < (c * c) * n2  # NaN (no neighbour): not grazing


_LEVELS = 1 << 16


@lru_cache(maxsize=8)
def _offset_table(sigma: float) -> np.ndarray:
    """(65536,) float32: uniform uint16 -> round(N(0, sigma)) (integer pixel offsets, |offset| <= 3)."""
    from math import erf, sqrt

    edges = [0.5 * (1 + erf((i + 0.5) / (sigma * sqrt(2)))) * _LEVELS for i in range(-3, 3)]
    table = (np.searchsorted(np.array(edges), np.arange(_LEVELS) + 0.5) - 3).astype(np.float32)
    table.flags.writeable = False
    return table


def simulate_depth(depth, intrinsics: Intrinsics, rng=None, noise: str = "realsense",
                   model: DepthSensorModel = REALSENSE) -> np.ndarray:
    """(H, W) float32 metres, NaN = no return: what the sensor `model` measures of the rendered
    `depth` ((H, W) metres, 0 or inf = no surface) seen with `intrinsics`. rng: a numpy Generator
    or a seed (the same one gives the same measurement; None: a fresh one). noise="none": the clean
    depth."""
    if noise not in NOISE_MODELS:
        raise InputError(f"depth noise must be one of {NOISE_MODELS}, got {noise!r}")
    z = _clean(depth)
    if z.shape != intrinsics.shape:
        raise InputError(f"the depth image is {z.shape[1]}x{z.shape[0]} but the camera is "
                         f"{intrinsics.width}x{intrinsics.height}")
    if noise == "none":
        z[np.isinf(z)] = np.nan
        return z
    import cv2

    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    H, W = z.shape
    drop = _edge_band(z, model, rng)
    drop |= _grazing(z, intrinsics, model)
    z[drop] = np.nan
    u16 = rng.integers(0, _LEVELS, size=(3, H, W), dtype=np.uint16)  # jitter x, y; dropouts
    if model.lateral_jitter_px > 0:
        table = _offset_table(model.lateral_jitter_px)
        mx = table[u16[0]]
        mx += np.arange(W, dtype=np.float32)
        my = table[u16[1]]
        my += np.arange(H, dtype=np.float32)[:, None]
        z = cv2.remap(z, np.clip(mx, 0, W - 1, out=mx), np.clip(my, 0, H - 1, out=my), cv2.INTER_NEAREST)
    with np.errstate(invalid="ignore"):
        z += model.sigma(z).astype(np.float32) * rng.standard_normal((H, W), dtype=np.float32)
    if model.quantisation_m > 0:
        q = model.quantisation_m
        z = (np.rint(z.astype(np.float64) / q) * q).astype(np.float32)
    lost = u16[2] < int(round(model.dropout * _LEVELS))
    with np.errstate(invalid="ignore"):
        lost |= ~(z > 0) | (z > model.max_range_m)
    z[lost] = np.nan
    return z
