"""SE(3) for rbot: poses are 4x4 float64 ``T_a_b`` with p_a = T_a_b @ p_b, metres and radians.

Twists are 6-vectors ``(omega, v)``: rotation (rad) first, then translation (m).
"""
from __future__ import annotations

import math

import numpy as np

from .errors import InputError

#: Largest max|R^T R - I| accepted as a rotation written with limited precision.  Rounding a rotation
#: to 5 significant digits (or 5 decimals) leaves at most 3e-5 (each entry off by <= 5e-6, each entry
#: of R^T R a sum of three such products); 6 decimals (RBOT, BCOT) leave <= 3e-6.  Accepted rotations
#: are projected to the nearest rotation (SVD); beyond this the matrix is refused with a likely cause.
ROTATION_TOLERANCE = 1e-4
#: Below this the rotation is used as given (round-off of rbot's own arithmetic).
_EXACT = 1e-12
_BOTTOM = np.array([0.0, 0.0, 0.0, 1.0])
_EYE3 = np.eye(3)
_EYE4 = np.eye(4)


def skew(w: np.ndarray) -> np.ndarray:
    """3x3 matrix [w]_x with [w]_x @ a == cross(w, a)."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def exp_so3(omega: np.ndarray) -> np.ndarray:
    """Rotation matrix exp([omega]_x) (Rodrigues), omega shape (3,) in radians."""
    omega = np.asarray(omega, dtype=np.float64)
    theta = float(np.sqrt(omega @ omega))
    K = skew(omega)
    if theta < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    a = np.sin(theta) / theta
    b = (1.0 - np.cos(theta)) / (theta * theta)
    return np.eye(3) + a * K + b * K @ K


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector omega (3,) with exp_so3(omega) == R, |omega| <= pi."""
    cos = np.clip((np.trace(R) - 1.0) * 0.5, -1.0, 1.0)
    theta = float(np.arccos(cos))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-8:
        return 0.5 * w
    if np.pi - theta < 1e-4:
        # near pi: axis from the symmetric part, sign from w
        B = (R + np.eye(3)) * 0.5
        axis = np.sqrt(np.clip(np.diag(B), 0.0, None))
        k = int(np.argmax(axis))
        axis = B[k] / axis[k]
        axis /= np.linalg.norm(axis)
        if axis @ w < 0:
            axis = -axis
        return theta * axis
    return theta / (2.0 * np.sin(theta)) * w


def _left_jacobian(omega: np.ndarray) -> np.ndarray:
    theta = float(np.linalg.norm(omega))
    K = skew(omega)
    if theta < 1e-8:
        return np.eye(3) + 0.5 * K + K @ K / 6.0
    return (np.eye(3) + (1 - np.cos(theta)) / theta**2 * K
            + (theta - np.sin(theta)) / theta**3 * K @ K)


def exp_se3(xi: np.ndarray) -> np.ndarray:
    """4x4 pose exp(xi^) for a twist xi = (omega, v), shape (6,)."""
    xi = np.asarray(xi, dtype=np.float64)
    T = np.eye(4)
    T[:3, :3] = exp_so3(xi[:3])
    T[:3, 3] = _left_jacobian(xi[:3]) @ xi[3:]
    return T


def log_se3(T: np.ndarray) -> np.ndarray:
    """Twist xi = (omega, v), shape (6,), with exp_se3(xi) == T."""
    omega = log_so3(T[:3, :3])
    v = np.linalg.solve(_left_jacobian(omega), T[:3, 3])
    return np.concatenate([omega, v])


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 pose: T_b_a from T_a_b."""
    Ti = _EYE4.copy()
    Rt = T[:3, :3].T
    Ti[:3, :3] = Rt
    Ti[:3, 3] = -(Rt @ T[:3, 3])
    return Ti


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4x4 pose from a 3x3 rotation and a translation (3,) in metres."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def body_update(omega: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Right-multiplied body-frame pose variation: X -> exp([omega]_x) (X + tau), as a 4x4."""
    R = exp_so3(omega)
    return make_pose(R, R @ np.asarray(tau, dtype=np.float64))


def rotation_angle(R: np.ndarray) -> float:
    """Angle of a rotation matrix in radians, in [0, pi]."""
    return float(np.arccos(np.clip((np.trace(R) - 1.0) * 0.5, -1.0, 1.0)))


def _rotation_cause(R: np.ndarray, err: float) -> str:
    """A likely reason why a 3x3 matrix that should be a rotation is not one."""
    if np.abs(R).max() > 1.5:
        return ("its entries reach %.3g: is it a matrix of angles (degrees?) or a pose with the translation "
                "in the rotation block? pass a rotation matrix" % np.abs(R).max())
    s = np.linalg.svd(R, compute_uv=False)
    if s.min() < 1e-6:
        return "it is singular (a row or column is zero or repeated): is the matrix complete?"
    if s.max() - s.min() < 1e-3 * s.max() and abs(s.mean() - 1.0) > 1e-3:
        return f"it is a rotation scaled by {s.mean():.6g}: remove the scale (a mesh unit baked into the pose?)"
    return ("it has scale or shear (singular values %s); rotations written as text need at least 5 "
            "significant digits" % np.array2string(s, precision=4))


def check_rotation(R, name: str = "rotation", tolerance: float = ROTATION_TOLERANCE) -> np.ndarray:
    """Validate a 3x3 rotation given with limited precision and return the nearest rotation (float64).

    Accepted when max|R^T R - I| <= tolerance (default ROTATION_TOLERANCE, which covers rotations
    written with 5 significant digits) and det > 0; refused with InputError naming the measured
    error and the likely cause otherwise.
    """
    try:
        R = np.asarray(R, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a 3x3 array of real numbers, got {type(R).__name__}") from None
    if R.shape != (3, 3):
        hint = " (a 4x4 pose: pass its rotation T[:3, :3])" if R.shape == (4, 4) else ""
        raise InputError(f"{name} must be a 3x3 rotation, got shape {R.shape}{hint}")
    if not np.all(np.isfinite(R)):
        raise InputError(f"{name} contains NaN or infinite values")
    err = float(np.abs(R.T @ R - _EYE3).max())
    if not np.isfinite(err) or err > tolerance:
        raise InputError(f"{name} is not orthonormal: max |R^T R - I| = {err:.2e} (rbot accepts up to "
                         f"{tolerance:.0e}); {_rotation_cause(R, err)}")
    if np.linalg.det(R) < 0:
        raise InputError(f"{name} has det -1 (a reflection, e.g. a left-handed axis convention or a mirrored "
                         "mesh); pass a proper rotation")
    return R.copy() if err <= _EXACT else orthonormalize(R)


def check_pose(T, name: str = "T_camera_body") -> np.ndarray:
    """Validate a rigid 4x4 pose and return it as a new float64 array.

    Raises InputError when T is not 4x4, not a real floating array, not finite, has a bottom row
    other than (0, 0, 0, 1), or a rotation that is not orthonormal with det +1 to within
    ROTATION_TOLERANCE. A rotation within the tolerance (e.g. written as text with 6 decimals)
    is replaced by the nearest rotation.
    """
    if type(T) is np.ndarray and T.dtype == np.float64 and T.shape == (4, 4) and _is_exact_pose(T):
        return T.copy()  # the tracker's own poses: the full checks below would accept them unchanged
    if isinstance(T, (list, tuple)):
        try:
            T = np.array(T, dtype=np.float64)
        except (ValueError, TypeError):
            raise InputError(f"{name} must be a 4x4 matrix of numbers (a ragged or non-numeric nested list was "
                             "given)") from None
    arr = np.asarray(T)
    if arr.shape == (3, 4):
        raise InputError(f"{name} is 3x4 ([R|t]); rbot poses are 4x4: append the row (0, 0, 0, 1), "
                         "e.g. np.vstack([T, [0, 0, 0, 1]])")
    if arr.shape != (4, 4):
        raise InputError(f"{name} must be a 4x4 homogeneous pose matrix, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.floating):
        raise InputError(f"{name} must be a float array (float64 preferred), got dtype {arr.dtype}")
    arr = arr.astype(np.float64, copy=True)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or infinite values")
    if np.abs(arr[3] - _BOTTOM).max() > 1e-9:
        hint = ""
        if np.abs(arr[:3, 3]).max() < 1e-12 and np.abs(arr[3, :3]).max() > 0:
            hint = "; the translation is in the bottom row: the matrix looks transposed (pass T.T)"
        raise InputError(f"{name} must have bottom row (0, 0, 0, 1), got {arr[3].tolist()}{hint}")
    arr[:3, :3] = check_rotation(arr[:3, :3], f"{name} rotation")
    return arr


def _is_exact_pose(T: np.ndarray) -> bool:
    """True when T is finite, has the bottom row (0, 0, 0, 1) and a rotation with
    max|R^T R - I| <= _EXACT and det > 0: what check_pose returns unchanged. Python floats, not
    numpy calls: the tracker checks every pose it is given, and this is 10x cheaper."""
    (a, b, c, x), (d, e, f, y), (g, h, i, z), bottom = T.tolist()
    if bottom != [0.0, 0.0, 0.0, 1.0] or not all(math.isfinite(v) for v in (a, b, c, d, e, f, g, h, i, x, y, z)):
        return False
    cols = ((a, d, g), (b, e, h), (c, f, i))
    for r in range(3):
        for s in range(r, 3):
            dot = cols[r][0] * cols[s][0] + cols[r][1] * cols[s][1] + cols[r][2] * cols[s][2]
            if abs(dot - (1.0 if r == s else 0.0)) > _EXACT:
                return False
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) > 0


def orthonormalize(R: np.ndarray) -> np.ndarray:
    """Closest rotation matrix to R (SVD), to remove round-off drift."""
    U, _, Vt = np.linalg.svd(R)
    Q = U @ Vt
    if np.linalg.det(Q) < 0:
        U[:, -1] *= -1
        Q = U @ Vt
    return Q


def polar_step(T: np.ndarray, steps: int = 1) -> np.ndarray:
    """Copy of the 4x4 pose T with `steps` Newton steps of the polar decomposition on its rotation
    (R <- 1.5 R - 0.5 R R^T R): removes round-off drift near a rotation without orthonormalize's SVD."""
    T = T.copy()
    R = T[:3, :3]
    for _ in range(steps):
        R = 1.5 * R - 0.5 * R @ R.T @ R
    T[:3, :3] = R
    return T


#: A body farther than this (metres) is taken for a translation in millimetres.
MAX_DISTANCE_M = 50.0


def check_entering_pose(T, name: str = "T_camera_body",
                        fix: str = "give the translation in metres (divide millimetres by 1000)") -> np.ndarray:
    """The one check of a pose that starts or moves a track (Tracker.reset, Tracker.correct,
    MultiTracker.reset, the pose files of --init-pose and rbot track's --detections): check_pose,
    then the body in front of the camera and nearer than MAX_DISTANCE_M (a farther one is a
    translation in millimetres)."""
    T = check_pose(T, name)
    if not T[2, 3] > 0:
        raise InputError(f"{name}: the body is behind the camera (z = {T[2, 3]:.3f} m); T_camera_body maps body "
                         "points into the camera frame (OpenCV axes, z forward): is it T_body_camera (invert it)?")
    if T[2, 3] > MAX_DISTANCE_M:
        raise InputError(f"{name}: the body is {T[2, 3]:.4g} m away; is the translation in millimetres? {fix}")
    return T
