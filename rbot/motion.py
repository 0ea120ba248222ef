"""Constant-velocity motion prediction on SE(3) for the tracker's initial pose."""
from __future__ import annotations

import numpy as np

from .geometry import exp_se3, invert, log_se3


class ConstantVelocity:
    """Predicts T_{k+1} = T_k exp(gain * log(T_{k-1}^-1 T_k)) from the last two estimates.

    The velocity is a body-frame twist per frame; it is damped by `quality` in [0, 1] given with
    each estimate (0 forgets it) and cleared by reset().
    """

    def __init__(self, gain: float = 1.0):
        self.gain = float(gain)
        self.reset()

    def reset(self):
        self._last = None
        self._twist = None

    @property
    def velocity(self) -> np.ndarray:
        """(6,) twist per frame (omega, v) in the body frame; zeros when unknown."""
        return np.zeros(6) if self._twist is None else self._twist.copy()

    def update(self, T_camera_body: np.ndarray, quality: float = 1.0):
        """Record the estimate of a new frame; quality 0 (lost) drops the velocity."""
        q = float(np.clip(quality, 0.0, 1.0))
        if self._last is not None and q > 0:
            self._twist = q * log_se3(invert(self._last) @ T_camera_body)
        else:
            self._twist = None
        self._last = T_camera_body.copy() if q > 0 else None

    def replace_last(self, T_camera_body: np.ndarray):
        """The estimate of the current frame was refined on the same image: move the last pose
        there and keep the velocity (a refinement is not motion)."""
        if self._last is not None:
            self._last = T_camera_body.copy()

    def predict(self, T_camera_body: np.ndarray) -> np.ndarray:
        """Pose predicted for the next frame from the given current pose."""
        if self._twist is None:
            return T_camera_body.copy()
        return T_camera_body @ exp_se3(self.gain * self._twist)
