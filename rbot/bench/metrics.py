"""Pose error metrics (pure functions). Poses are 4x4 T_camera_body, metres; `_deg` in degrees."""
from __future__ import annotations

import numpy as np

from ..geometry import rotation_angle


def rotation_error_deg(R_est: np.ndarray, R_gt: np.ndarray) -> float:
    """Angle of R_est^T R_gt in degrees: arccos((trace - 1) / 2)."""
    return float(np.degrees(rotation_angle(np.asarray(R_est).T @ np.asarray(R_gt))))


def translation_error_m(t_est: np.ndarray, t_gt: np.ndarray) -> float:
    """Euclidean distance between translations (m)."""
    return float(np.linalg.norm(np.asarray(t_est) - np.asarray(t_gt)))


def pose_errors(T_est: np.ndarray, T_gt: np.ndarray) -> tuple[float, float]:
    """(translation error m, rotation error deg)."""
    return translation_error_m(T_est[:3, 3], T_gt[:3, 3]), rotation_error_deg(T_est[:3, :3], T_gt[:3, :3])


def rbot_success(T_est, T_gt, max_translation_m: float = 0.05, max_rotation_deg: float = 5.0) -> bool:
    """RBOT success: translation error <= 5 cm and rotation error <= 5 deg (defaults)."""
    et, er = pose_errors(T_est, T_gt)
    return bool(et <= max_translation_m and er <= max_rotation_deg)


def add_error(T_est, T_gt, vertices: np.ndarray) -> float:
    """ADD: mean distance (m) between model vertices (N, 3) moved by the two poses."""
    a = vertices @ T_est[:3, :3].T + T_est[:3, 3]
    b = vertices @ T_gt[:3, :3].T + T_gt[:3, 3]
    return float(np.linalg.norm(a - b, axis=1).mean())


def adds_error(T_est, T_gt, vertices: np.ndarray) -> float:
    """ADD-S: mean distance (m) from each ground-truth-posed vertex to the closest estimated one."""
    from scipy.spatial import cKDTree

    a = vertices @ T_est[:3, :3].T + T_est[:3, 3]
    b = vertices @ T_gt[:3, :3].T + T_gt[:3, 3]
    d, _ = cKDTree(a).query(b, k=1)
    return float(d.mean())


def opt_auc(errors_m, diameter_m: float) -> float:
    """OPT score: area under the success curve of per-frame mean-vertex errors over thresholds
    (j + 0.5) * 0.002 * diameter, j = 0..99, scaled to [0, 20]."""
    e = np.asarray(errors_m, dtype=np.float64)
    if e.size == 0:
        return 0.0
    thresholds = (np.arange(100) + 0.5) * 0.002 * diameter_m
    success = (e[None, :] <= thresholds[:, None]).mean(axis=1)
    return float(20.0 * success.mean())
