"""Undistortion of raw frames: one precomputed OpenCV map per camera, one remap per frame.

The undistorted image keeps the camera matrix K and the size of the raw frames, so the tracker
works with `Intrinsics.pinhole()` of the same fx, fy, cx, cy (pixel centres at integers).
"""
from __future__ import annotations

import os

import numpy as np

from .camera import Intrinsics
from .errors import InputError

#: Largest side of a camera OpenCV's CV_16SC2 undistortion maps can address.
MAX_SIDE = 32767
#: Bytes per pixel of the two maps (CV_16SC2 coordinates, CV_16UC1 interpolation weights).
MAP_BYTES_PER_PIXEL = 6


def _physical_memory():
    """Bytes of RAM of this machine, or None where the OS does not say."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return None


class Undistorter:
    """frame (H, W, 3) uint8 of a distorted camera -> the same frame as a pinhole camera would see it."""

    def __init__(self, intrinsics: Intrinsics):
        import cv2

        self.intrinsics = intrinsics
        self._cv2 = cv2
        w, h = intrinsics.width, intrinsics.height
        if max(w, h) > MAX_SIDE:
            raise InputError(f"a distorted camera of {w} x {h} px cannot be undistorted here: OpenCV's maps hold "
                             f"coordinates up to {MAX_SIDE} px; undistort the frames yourself and pass the camera "
                             "without distortion")
        need, have = w * h * MAP_BYTES_PER_PIXEL, _physical_memory()
        if have is not None and need > have // 2:
            raise InputError(f"the undistortion maps of a {w} x {h} px camera need {need / 2**30:.1f} GiB, more than "
                             f"half of this machine's {have / 2**30:.1f} GiB; undistort the frames yourself and pass "
                             "the camera without distortion, or track smaller frames (Intrinsics.scaled)")
        K = intrinsics.K
        dist = np.asarray(intrinsics.distortion, dtype=np.float64)
        self._map1, self._map2 = cv2.initUndistortRectifyMap(K, dist, None, K, (intrinsics.width, intrinsics.height),
                                                             cv2.CV_16SC2)

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        return self._cv2.remap(frame, self._map1, self._map2, self._cv2.INTER_LINEAR,
                               borderMode=self._cv2.BORDER_CONSTANT)
