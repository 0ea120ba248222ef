"""Silhouette twins: turns of a body that leave its silhouette as it is, found from its templates.

A mug turned 180 deg about the line through its handle is upside down with the same outline from
every side; a flat bottle turned half a turn about its axis too. A tracker of contours and colour
histograms cannot tell a pose from its twin, so where it has to choose between them (a pose search
that jumps) it takes, of those the frame scores alike, the one nearest its track. Found here by
projecting the template contour of a few dozen views at each pose T and at T S, for S the turns by
90, 120, 180, 240 and 270 deg about the body axes (symmetry axes of the bundled and RBOT bodies lie
along their box axes, through the box middle, the body origin).
"""
from __future__ import annotations

import numpy as np

from .geometry import exp_so3, rotation_angle

TWIN_MEDIAN, TWIN_MAX = 0.035, 0.05  # contour distance (share of the projected radius) over the views
TWIN_MIN_POINTS = 100  # contour points per view that twins_report needs to judge reliably
SAME_DEG, SAME_DIAMETERS = 10.0, 0.1  # alike(): poses this close in rotation and translation are one
_CACHE: dict = {}


def contour_distance(templates, intrinsics, T_a, T_b, n_points: int = 100) -> float:
    """How far apart the silhouettes of two poses are: the mean distance (px) from each projected
    template contour point of one pose to the nearest of the other's, both ways, over the body's
    projected radius (half the template diameter at the depth of T_b). The bundled mug and the mug
    upside down: 0.015 (median over its test trajectory); a turn of 3 deg: 0.019, of 5 deg: 0.025."""
    from .method import Projection

    a, b = (Projection(templates, T, n_points, intrinsics).center for T in (T_a, T_b))
    d = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2))
    radius_px = 0.5 * templates.diameter * intrinsics.fx / max(float(T_b[2, 3]), 1e-6)
    return float(0.5 * (d.min(axis=1).mean() + d.min(axis=0).mean()) / radius_px)


def candidate_turns() -> list:
    """(3, 3) body-frame rotations tried as twins: 90-270 deg about the body x, y and z axes."""
    out = []
    for axis in np.eye(3):
        for deg in (90.0, 120.0, 180.0, 240.0, 270.0):
            out.append(exp_so3(axis * np.radians(deg)))
    return out


def silhouette_twins(templates, intrinsics, n_views: int = 42) -> list:
    """(3, 3) body-frame rotations S with the silhouette of T S within TWIN_MEDIAN of T's at the
    median and TWIN_MAX at most over `n_views` poses (the view directions of a coarse sphere, at 4
    body diameters; a turn of 3 deg gives 0.024 / 0.044 there, the bundled mug upside down 0.027 /
    0.043); cached per templates (by mesh hash and shape)."""
    from .pose_search import PoseSearch

    key = (templates.mesh_hash, templates.n_views, templates.n_points, float(templates.diameter))
    if key in _CACHE:
        return _CACHE[key]
    Ts = PoseSearch.grid(n_inplane=1)[:n_views]
    Ts[:, 2, 3] = 4.0 * templates.diameter
    twins = []
    for S in candidate_turns():
        TS = [turned(T, S) for T in Ts]
        d = []
        for T, T2 in zip(Ts, TS):
            d.append(contour_distance(templates, intrinsics, T2, T))
            if d[-1] > TWIN_MAX:
                break
        if d[-1] <= TWIN_MAX and np.median(d) <= TWIN_MEDIAN:
            twins.append(S)
    _CACHE[key] = twins
    return twins


def describe_turn(S) -> str:
    """A body-frame turn of candidate_turns() in words: '180 deg about the body z axis'."""
    from scipy.spatial.transform import Rotation

    rv = Rotation.from_matrix(np.asarray(S, dtype=np.float64)).as_rotvec()
    k = int(np.argmax(np.abs(rv)))
    deg = float(np.degrees(np.linalg.norm(rv)))
    if rv[k] < 0:
        deg = 360.0 - deg
    return f"{deg:.0f} deg about the body {'xyz'[k]} axis"


def twins_report(templates) -> str:
    """One line for a user: the body's silhouette twins (silhouette_twins, on a 640 x 480 camera
    with a 500 px focal length; the contour distance does not depend on the camera), or that it has
    none, or that templates of fewer than TWIN_MIN_POINTS points per view cannot tell. Only turns
    about axes through the body origin are tried: a body symmetric about another point (a bottle
    whose origin is at its base, upside down) may have more twins than it reports."""
    from .camera import Intrinsics

    if templates.n_points < TWIN_MIN_POINTS:  # measured: the bundled house's twin is missed with 50
        return (f"silhouette twins: not checked (it needs templates of {TWIN_MIN_POINTS} or more points per view; "
                f"these have {templates.n_points})")
    twins = silhouette_twins(templates, Intrinsics(500.0, 500.0, 319.5, 239.5, 640, 480))
    if not twins:
        return ("silhouette twins: none (no turn of 90-270 deg about a body axis through the body origin keeps "
                "its outline)")
    turns = "; ".join(describe_turn(S) for S in twins)
    return (f"silhouette twins: {turns}, through the body origin (the same outline from every view: rbot "
            "tells such poses apart by their colours only, and Tracker.initialize calls a start ambiguous when "
            "such candidates score alike)")


def turned(T, S) -> np.ndarray:
    """The pose T with the body turned by the body-frame rotation S about its origin: T [S 0; 0 1]."""
    out = np.array(T, dtype=np.float64)
    out[:3, :3] = out[:3, :3] @ S
    return out


def alike(T_a, T_b, twins, diameter: float) -> bool:
    """T_b is T_a or one of its twins T_a S, to SAME_DEG and SAME_DIAMETERS x `diameter` (m)."""
    reach = SAME_DIAMETERS * diameter
    if np.linalg.norm(np.asarray(T_a)[:3, 3] - np.asarray(T_b)[:3, 3]) > reach:
        return False
    return any(np.degrees(rotation_angle(A[:3, :3].T @ np.asarray(T_b)[:3, :3])) <= SAME_DEG
               for A in [np.asarray(T_a)] + [turned(T_a, S) for S in twins])
