"""Undistortion of raw frames: one precomputed OpenCV map per camera, one remap per frame.

The undistorted image keeps the camera matrix K and the size of the raw frames, so the tracker
works with `Intrinsics.pinhole()` of the same fx, fy, cx, cy (pixel centres at integers).
"""
from __future__ import annotations

import numpy as np

from .camera import Intrinsics


class Undistorter:
    """frame (H, W, 3) uint8 of a distorted camera -> the same frame as a pinhole camera would see it."""

    def __init__(self, intrinsics: Intrinsics):
        import cv2

        self.intrinsics = intrinsics
        self._cv2 = cv2
        K = intrinsics.K
        dist = np.asarray(intrinsics.distortion, dtype=np.float64)
        self._map1, self._map2 = cv2.initUndistortRectifyMap(K, dist, None, K, (intrinsics.width, intrinsics.height),
                                                             cv2.CV_16SC2)

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        return self._cv2.remap(frame, self._map1, self._map2, self._cv2.INTER_LINEAR,
                               borderMode=self._cv2.BORDER_CONSTANT)
