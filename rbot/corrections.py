"""Late corrections: a pose another system computed for an earlier frame (Tracker.correct).

The tracker keeps the poses it returned for its last HISTORY frames (PoseHistory; frame 0 is the
frame of the last reset, every track() call is the next frame, refine() stays on the same one). A
correction T_c for frame k replaces the tracked pose T_k there and keeps the motion tracked since:
every later pose T_j becomes T_c T_k^-1 T_j, the current one included, and the tracker continues
from it (motion model and last good pose moved with it). A correction that disagrees with a
confident track (confidence >= CONFIDENT at frame k) by more than MAX_DISAGREEMENT_M or
MAX_DISAGREEMENT_DEG is not applied but reported; so is one for a frame the history no longer
holds, or a future one.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .geometry import check_pose, invert, rotation_angle

HISTORY = 300
CONFIDENT = 0.8
MAX_DISAGREEMENT_M = 0.03
MAX_DISAGREEMENT_DEG = 10.0


class PoseHistory:
    """(frame index, T_camera_body, confidence) of the last `maxlen` frames, oldest first."""

    def __init__(self, maxlen: int = HISTORY):
        self.frames = deque(maxlen=maxlen)
        self.index = -1  # the current frame's index; -1 before the first reset

    def start(self, T) -> None:
        """A reset: the frame of the reset is frame 0, at T (or unknown)."""
        self.frames.clear()
        self.index = 0
        if T is not None:
            self.frames.append((0, T.copy(), 1.0))

    def record(self, T, confidence: float, same_frame: bool) -> None:
        if self.index < 0:
            self.index = 0
        elif not same_frame:
            self.index += 1
        if same_frame and self.frames and self.frames[-1][0] == self.index:
            self.frames.pop()
        self.frames.append((self.index, T.copy(), float(confidence)))

    def at(self, k: int):
        for i, T, c in self.frames:
            if i == k:
                return T, c
        return None

    def shift(self, k: int, D: np.ndarray) -> None:
        """Left-multiply the poses of frames >= k by D (a correction)."""
        self.frames = deque(((i, D @ T if i >= k else T, c) for i, T, c in self.frames), maxlen=self.frames.maxlen)


@dataclass
class CorrectionResult:
    """applied: the correction was taken; T_camera_body: the current pose to continue from (the
    corrected one, or the tracked one when not applied); reason: why not, '' when applied;
    disagreement_m / disagreement_deg: the correction against the tracked pose of its frame."""

    applied: bool
    T_camera_body: np.ndarray | None
    reason: str
    disagreement_m: float = float("nan")
    disagreement_deg: float = float("nan")


def correct(tracker, T_camera_body, frame_index: int, force: bool = False) -> CorrectionResult:
    """Apply a late correction to `tracker` (see the module docstring). force=True applies it even
    when it disagrees with a confident track."""
    T_c = check_pose(T_camera_body, "correction T_camera_body")
    if isinstance(frame_index, bool) or not isinstance(frame_index, (int, np.integer)):
        raise InputError(f"frame_index must be an integer frame number (0 = the frame of the last reset), "
                         f"got {frame_index!r}")
    h = tracker.history
    current = h.at(h.index)
    T_now = None if current is None else current[0]
    if h.index < 0:
        return CorrectionResult(False, None, "the tracker has not been reset on a frame yet")
    if frame_index > h.index:
        return CorrectionResult(False, T_now, f"frame {frame_index} is in the future (the current frame is {h.index})")
    got = h.at(int(frame_index))
    if got is None:
        oldest = h.frames[0][0] if h.frames else h.index
        return CorrectionResult(False, T_now, f"frame {frame_index} is older than the {h.frames.maxlen} frames kept "
                                f"(oldest {oldest}); correct with tracker.reset(frame, pose) on a current frame")
    T_k, conf_k = got
    d_m = float(np.linalg.norm(T_c[:3, 3] - T_k[:3, 3]))
    d_deg = float(np.degrees(rotation_angle(T_k[:3, :3].T @ T_c[:3, :3])))
    if not force and conf_k >= CONFIDENT and (d_m > MAX_DISAGREEMENT_M or d_deg > MAX_DISAGREEMENT_DEG):
        return CorrectionResult(False, T_now, f"it disagrees with a confident track (confidence {conf_k:.2f}) by "
                                f"{100 * d_m:.1f} cm / {d_deg:.1f} deg; force=True applies it anyway", d_m, d_deg)
    D = T_c @ invert(T_k)
    h.shift(int(frame_index), D)
    T_new = h.at(h.index)[0]
    tracker.motion.replace_last(T_new)  # the motion model and the last good pose move with the track
    if tracker._last_good is not None:
        tracker._last_good = D @ tracker._last_good
    return CorrectionResult(True, T_new.copy(), "", d_m, d_deg)
