"""Foreground / background colour histograms over raw 8-bit RGB and their pixel posteriors."""
from __future__ import annotations

import numpy as np

from .errors import InputError

_ALLOWED_BINS = (2, 4, 8, 16, 32, 64)


class ColorHistograms:
    """Joint RGB histograms with n_bins per channel (value >> (8 - log2 n_bins)).

    fg, bg: (n_bins**3,) float64, each sums to 1 once initialised. posterior_f: p_f(y) =
    H_f / (H_f + H_b) per bin (0.5 where both are empty), kept in sync with every update.
    Internally both are stored as raw arrays times a common `scale`, so that the compiled path can
    decay them by a learning rate in O(1) and touch only the bins seen in a frame.
    """

    def __init__(self, n_bins: int = 32):
        if n_bins not in _ALLOWED_BINS:
            raise InputError(f"n_bins must be one of {_ALLOWED_BINS}, got {n_bins}")
        self.n_bins = n_bins
        self.shift = 8 - int(np.log2(n_bins))
        size = n_bins**3
        self.raw_fg = np.zeros(size)
        self.raw_bg = np.zeros(size)
        self.scale = 1.0
        self.posterior_f = np.full(size, 0.5)
        self.initialized = False

    @property
    def fg(self) -> np.ndarray:
        return self.raw_fg * self.scale

    @property
    def bg(self) -> np.ndarray:
        return self.raw_bg * self.scale

    def materialise(self) -> None:
        """Fold the common scale into the raw arrays (scale becomes 1)."""
        if self.scale != 1.0:
            self.raw_fg *= self.scale
            self.raw_bg *= self.scale
            self.scale = 1.0

    def bin_index(self, rgb: np.ndarray) -> np.ndarray:
        """(..., 3) uint8 colours -> (...,) bin indices."""
        c = (rgb >> self.shift).astype(np.intp)
        b = self.n_bins
        return (c[..., 0] * b + c[..., 1]) * b + c[..., 2]

    def posterior(self, rgb: np.ndarray) -> np.ndarray:
        """(..., 3) uint8 colours -> (...,) p_f of their bins."""
        return self.posterior_f[self.bin_index(rgb)]

    def update(self, fg_pixels: np.ndarray, bg_pixels: np.ndarray, rate_f: float, rate_b: float) -> bool:
        """H <- (1 - rate) H + rate C / sum(C) with this frame's counts C of (M, 3) uint8 pixels.
        Rates of 1 replace the histograms (initialisation). A side with no pixel is left as is;
        returns False if either side had none."""
        size = self.n_bins**3
        return self.update_counts(np.bincount(self.bin_index(fg_pixels), minlength=size).astype(np.float64),
                                  np.bincount(self.bin_index(bg_pixels), minlength=size).astype(np.float64),
                                  rate_f, rate_b)

    def update_counts(self, fg_counts: np.ndarray, bg_counts: np.ndarray, rate_f: float, rate_b: float) -> bool:
        """The same update from raw per-bin counts (n_bins**3,) of this frame."""
        self.materialise()
        ok = True
        for counts, name, rate in ((fg_counts, "raw_fg", rate_f), (bg_counts, "raw_bg", rate_b)):
            total = counts.sum()
            if total == 0:
                ok = False
                continue
            counts = counts / total
            h = getattr(self, name)
            if not self.initialized:
                h[:] = counts
            else:
                h *= 1.0 - rate
                h += rate * counts
        if ok:
            self.initialized = True
        s = self.raw_fg + self.raw_bg
        with np.errstate(invalid="ignore", divide="ignore"):
            self.posterior_f = np.where(s > 0, self.raw_fg / np.where(s > 0, s, 1.0), 0.5)
        return ok

    def separability(self) -> float:
        """E_fg[p_f] - E_bg[p_f]: the inside/outside contrast of the posteriors that a perfect pose
        would show under this colour model (1 for disjoint colours, 0 for identical ones)."""
        tf, tb = float(self.raw_fg.sum()), float(self.raw_bg.sum())
        if tf <= 0 or tb <= 0:
            return 0.0
        # einsum, not @: a BLAS dot may wake BLAS threads, which stall when the other cores are busy
        return (float(np.einsum("i,i->", self.raw_fg, self.posterior_f)) / tf
                - float(np.einsum("i,i->", self.raw_bg, self.posterior_f)) / tb)

    def reset(self):
        self.raw_fg[:] = 0.0
        self.raw_bg[:] = 0.0
        self.scale = 1.0
        self.posterior_f[:] = 0.5
        self.initialized = False
