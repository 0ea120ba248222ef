"""Line residuals, their Jacobian with respect to a body-frame twist, and the Tikhonov-damped
Newton step. Signs: gradient and Hessian are of the log-likelihood; the step maximises it."""
from __future__ import annotations

import numpy as np

from .geometry import body_update


def residuals_and_jacobian(lines, T_camera_body: np.ndarray, fx: float, fy: float, cx: float, cy: float):
    """delta (M,) = k (n . (pi(X_c) - c) - delta_r) in segments, positive outward, and its
    Jacobian J (M, 6) = d delta / d (omega, tau) for T <- T exp-update(omega, tau) (body frame)."""
    R = T_camera_body[:3, :3]
    Xb = lines.points_body
    Xc = Xb @ R.T + T_camera_body[:3, 3]
    x, y, z = Xc[:, 0], Xc[:, 1], Xc[:, 2]
    iz = 1.0 / z
    u = fx * x * iz + cx
    v = fy * y * iz + cy
    nu, nv = lines.normal[:, 0], lines.normal[:, 1]
    k = lines.k
    delta = k * (nu * (u - lines.center[:, 0]) + nv * (v - lines.center[:, 1]) - lines.delta_r)
    a_c = np.empty_like(Xc)
    a_c[:, 0] = k * nu * fx * iz
    a_c[:, 1] = k * nv * fy * iz
    a_c[:, 2] = -k * (nu * fx * x + nv * fy * y) * iz * iz
    a_b = a_c @ R
    J = np.empty((len(Xb), 6))
    J[:, 0] = Xb[:, 1] * a_b[:, 2] - Xb[:, 2] * a_b[:, 1]  # X_b x a_b
    J[:, 1] = Xb[:, 2] * a_b[:, 0] - Xb[:, 0] * a_b[:, 2]
    J[:, 2] = Xb[:, 0] * a_b[:, 1] - Xb[:, 1] * a_b[:, 0]
    J[:, 3:] = a_b
    return delta, J


def local_derivative(lines, delta: np.ndarray, learning_rate: float):
    """Finite-difference slope of the log distribution between the bins bracketing delta, times the
    learning rate, over the variance; lines whose delta falls outside the distribution are dropped.
    Returns (derivative (M,), keep mask (M,))."""
    D = lines.prob.shape[1]
    c = delta + (D - 1) / 2.0
    hi = np.floor(c).astype(np.intp) + 1
    lo = hi - 1
    keep = (lo >= 0) & (hi < D)
    hi_c = np.clip(hi, 0, D - 1)
    lo_c = np.clip(lo, 0, D - 1)
    rows = np.arange(len(delta))
    d = learning_rate * (np.log(lines.prob[rows, hi_c]) - np.log(lines.prob[rows, lo_c])) / lines.variance
    return np.where(keep, d, 0.0), keep


def newton_step(gradient: np.ndarray, hessian: np.ndarray, tikhonov_rotation: float, tikhonov_translation: float):
    """Solve (Lambda - H) theta = g; returns theta (6,) or None if the system is singular."""
    A = -hessian
    A[0, 0] += tikhonov_rotation
    A[1, 1] += tikhonov_rotation
    A[2, 2] += tikhonov_rotation
    A[3, 3] += tikhonov_translation
    A[4, 4] += tikhonov_translation
    A[5, 5] += tikhonov_translation
    try:
        theta = np.linalg.solve(A, gradient)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(theta)):
        return None
    return theta


def apply_update(T_camera_body: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """T <- T @ Delta with Delta: X -> exp([omega]_x) (X + tau), theta = (omega, tau)."""
    return T_camera_body @ body_update(theta[:3], theta[3:])
