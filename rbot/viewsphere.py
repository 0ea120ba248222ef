"""Geodesic sphere of template views around a body."""
from __future__ import annotations

import numpy as np

from .errors import InputError

#: Body-frame reference that appears as "down" (image +v) in every template view.
DOWN_REFERENCE = np.array([0.0, 1.0, 0.0])
_FALLBACK_X = np.array([1.0, 0.0, 0.0])


def view_directions(n_divides: int) -> np.ndarray:
    """(10 * 4**n + 2, 3) unit vectors from the body origin to the view cameras, deterministic order."""
    import trimesh

    if int(n_divides) != n_divides or not 0 <= n_divides <= 6:
        raise InputError(f"n_divides must be an integer in 0..6, got {n_divides}")
    v = np.asarray(trimesh.creation.icosphere(subdivisions=int(n_divides), radius=1.0).vertices, dtype=np.float64)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def look_at_rotation(direction: np.ndarray) -> np.ndarray:
    """R_body_camera (3x3, columns = camera x, y, z in the body frame) of a camera at distance along
    `direction` (unit, body frame) looking at the body origin, with DOWN_REFERENCE as image down."""
    return look_at_rotations(np.asarray(direction, dtype=np.float64)[None])[0]


def look_at_rotations(directions: np.ndarray) -> np.ndarray:
    """(N, 3, 3) look_at_rotation of each row of `directions` (N, 3)."""
    z = -np.asarray(directions, dtype=np.float64)
    x = np.cross(DOWN_REFERENCE, z)
    n = np.linalg.norm(x, axis=1)
    along = n < 1e-6  # looking along DOWN_REFERENCE: any x perpendicular to z
    x[along] = _FALLBACK_X - z[along] * (z[along] @ _FALLBACK_X)[:, None]
    n[along] = np.linalg.norm(x[along], axis=1)
    x /= n[:, None]
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=2)


def view_pose(direction: np.ndarray, radius: float) -> np.ndarray:
    """T_camera_body of the template view camera at `radius` metres along `direction`."""
    R_bc = look_at_rotation(direction)
    T = np.eye(4)
    T[:3, :3] = R_bc.T
    T[:3, 3] = -R_bc.T @ (np.asarray(direction) * radius)
    return T
