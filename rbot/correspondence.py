"""Correspondence lines across the predicted contour and the contour-location distributions.

All lines of one body at one scale are handled at once. Units: pixels in the image, `segments`
of `scale` pixels along a line; line index runs from inside (object) to outside (background).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def step_function(function_length: int, amplitude: float, slope: float) -> np.ndarray:
    """Smoothed step h_f at x_i = i - (L_f - 1)/2: 1/2 - a tanh(x / (2 s)), or 1/2 - a sign(x) for s = 0."""
    x = np.arange(function_length) - (function_length - 1) / 2.0
    if slope > 0:
        return 0.5 - amplitude * np.tanh(x / (2.0 * slope))
    return 0.5 - amplitude * np.sign(x)


def min_variance(amplitude: float, slope: float) -> float:
    """sigma^2_min = max(1 / (2 atanh(2 a)^2), s) in segments^2."""
    return max(1.0 / (2.0 * np.arctanh(2.0 * amplitude) ** 2), slope)


@dataclass
class Lines:
    """Valid correspondence lines of one body (M lines).

    points_body (M, 3) model points; center (M, 2) projected contour point c; normal (M, 2) unit
    image normal; k (M,) px -> segment factor |n_major| / scale; delta_r (M,) px offset of the
    discrete line centre along n; mean, variance (M,) of the contour location (segments, relative
    to the discrete centre); prob (M, D) the distribution; seg_f (M, n_segments) P_f per segment.
    """

    points_body: np.ndarray
    center: np.ndarray
    normal: np.ndarray
    k: np.ndarray
    delta_r: np.ndarray
    mean: np.ndarray
    variance: np.ndarray
    prob: np.ndarray
    seg_f: np.ndarray
    scale: int

    def __len__(self):
        return len(self.k)


def line_pixels(center: np.ndarray, normal: np.ndarray, scale: int, n_segments: int):
    """Discrete pixels of each line (dominant-axis sampling).

    Returns u, v (M, L) int pixel coordinates ordered inside -> outside, k (M,) and delta_r (M,)."""
    L = n_segments * scale
    half = (L - 1) / 2.0
    nu, nv = normal[:, 0], normal[:, 1]
    horizontal = np.abs(nv) < np.abs(nu)
    n_major = np.where(horizontal, nu, nv)
    n_minor = np.where(horizontal, nv, nu)
    c_major = np.where(horizontal, center[:, 0], center[:, 1])
    c_minor = np.where(horizontal, center[:, 1], center[:, 0])
    m0 = np.floor(c_major - half + 0.5)
    j = np.arange(L, dtype=np.float64)
    # inside -> outside: ascending major coordinate when the normal points along +major
    major = np.where(n_major[:, None] > 0, m0[:, None] + j, m0[:, None] + (L - 1) - j)
    minor = np.floor(c_minor[:, None] + (n_minor / n_major)[:, None] * (major - c_major[:, None]) + 0.5)
    u = np.where(horizontal[:, None], major, minor).astype(np.intp)
    v = np.where(horizontal[:, None], minor, major).astype(np.intp)
    k = np.abs(n_major) / scale
    delta_r = (m0 + half - c_major) / n_major
    return u, v, k, delta_r


def segment_probabilities(pf_pixels: np.ndarray, scale: int, n_segments: int) -> np.ndarray:
    """(M, L) pixel posteriors -> (M, n_segments) normalised segment foreground probabilities."""
    if scale == 1:
        return pf_pixels
    p = pf_pixels.reshape(len(pf_pixels), n_segments, scale)
    f = p.prod(axis=2)
    b = (1.0 - p).prod(axis=2)
    s = f + b
    return np.where(s > 0, f / np.where(s > 0, s, 1.0), 0.5)


def distributions(seg_f: np.ndarray, h_f: np.ndarray, distribution_length: int):
    """Log distribution (M, D) of the contour position d = 0..D-1 (between segments d + L_f/2 - 1
    and d + L_f/2), by sliding the step template h_f over the segment probabilities:
    log p(d) = sum_i log(P_f(seg_{d+i}) h_f(x_i) + P_b(seg_{d+i}) h_b(x_i)) + const."""
    logp = np.zeros((len(seg_f), distribution_length))
    for i in range(len(h_f)):
        pf = seg_f[:, i:i + distribution_length]
        logp += np.log(pf * h_f[i] + (1.0 - pf) * (1.0 - h_f[i]))
    logp -= logp.max(axis=1, keepdims=True)
    logp -= np.log(np.exp(logp).sum(axis=1, keepdims=True))
    return logp


def moments(logp: np.ndarray, var_min: float):
    """Mean (segments, relative to the line centre) and variance (>= var_min) of each distribution."""
    D = logp.shape[1]
    p = np.exp(logp)
    r = np.arange(D) - (D - 1) / 2.0
    mean = p @ r
    var = p @ (r * r) - mean * mean
    return mean, np.maximum(var, var_min)
