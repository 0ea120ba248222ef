"""Constant-velocity motion prediction on SE(3) for the tracker's initial pose."""
from __future__ import annotations

import numpy as np

from .geometry import exp_se3, invert, log_se3


def image_motion_px(T_from: np.ndarray, T_to: np.ndarray, radius: float, intrinsics) -> float:
    """How far (px) a body of `radius` (m) moves in the image from pose T_from to T_to: the shift
    of its projected origin plus the rotation angle x radius at the depth of T_to (inf when either
    origin is behind the camera)."""
    cam = intrinsics
    (xa, ya, za), (xb, yb, zb) = T_from[:3, 3].tolist(), T_to[:3, 3].tolist()
    if min(za, zb) <= 1e-3:
        return float("inf")
    shift = np.hypot(cam.fx * (xb / zb - xa / za), cam.fy * (yb / zb - ya / za))
    cos = (np.trace(T_to[:3, :3] @ T_from[:3, :3].T) - 1.0) / 2.0
    return float(shift + np.arccos(min(max(cos, -1.0), 1.0)) * radius * max(cam.fx, cam.fy) / zb)


class ConstantVelocity:
    """Predicts T_{k+1} = T_k exp(gain * q * log(T_{k-1}^-1 T_k)) from the last two estimates.

    The velocity is a body-frame twist per frame; it is damped by `quality` q in [0, 1] given with
    each estimate (0 forgets it) and cleared by reset(). With gain * q == 1 (a confident track and
    the default gain) the prediction is the product T_k T_{k-1}^-1 T_k, computed without the
    log/exp round trip (the same pose to round-off, a tenth of the cost).
    """

    def __init__(self, gain: float = 1.0):
        self.gain = float(gain)
        self.reset()

    def reset(self):
        self._last = None
        self._delta = None  # T_{k-1}^-1 T_k (4x4), None when the velocity is unknown
        self._quality = 0.0

    @property
    def velocity(self) -> np.ndarray:
        """(6,) twist per frame (omega, v) in the body frame; zeros when unknown."""
        return np.zeros(6) if self._delta is None else self._quality * log_se3(self._delta)

    def update(self, T_camera_body: np.ndarray, quality: float = 1.0):
        """Record the estimate of a new frame; quality 0 (lost) drops the velocity."""
        q = float(np.clip(quality, 0.0, 1.0))
        if self._last is not None and q > 0:
            self._delta = invert(self._last) @ T_camera_body
            self._quality = q
        else:
            self._delta = None
        self._last = T_camera_body.copy() if q > 0 else None

    def replace_last(self, T_camera_body: np.ndarray):
        """The estimate of the current frame was refined on the same image: move the last pose
        there and keep the velocity (a refinement is not motion)."""
        if self._last is not None:
            self._last = T_camera_body.copy()

    def predict(self, T_camera_body: np.ndarray) -> np.ndarray:
        """Pose predicted for the next frame from the given current pose."""
        if self._delta is None:
            return T_camera_body.copy()
        s = self.gain * self._quality
        if s == 1.0:
            return T_camera_body @ self._delta
        return T_camera_body @ exp_se3(s * log_se3(self._delta))
