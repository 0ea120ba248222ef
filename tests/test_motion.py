import numpy as np
import pytest

from rbot import RBOT_INTRINSICS, Tracker, TrackerConfig
from rbot.geometry import exp_se3
from rbot.bench.metrics import pose_errors
from rbot.motion import ConstantVelocity
from conftest import render_over_photo, requires_render
from test_tracker import _pose

CAM = RBOT_INTRINSICS


def test_constant_velocity_prediction_is_exact():
    V = exp_se3(np.array([0.02, -0.05, 0.03, 0.004, 0.01, -0.006]))
    T = _pose([0.3, 0.2, 0.1], [0.0, 0.0, 0.7])
    m = ConstantVelocity()
    assert np.array_equal(m.predict(T), T)  # no history: no motion
    for _ in range(6):
        m.update(T)
        nxt = T @ V
        if _ > 0:
            assert np.allclose(m.predict(T), nxt, atol=1e-12)
        T = nxt


def test_reset_and_damping_clear_the_velocity():
    V = exp_se3(np.array([0.0, 0.1, 0.0, 0.01, 0.0, 0.0]))
    m = ConstantVelocity()
    T = np.eye(4)
    m.update(T)
    m.update(T @ V)
    assert np.abs(m.velocity).sum() > 0
    m.reset()
    assert np.array_equal(m.velocity, np.zeros(6))
    m.update(T)
    m.update(T @ V, quality=0.5)
    assert np.allclose(m.velocity, 0.5 * np.array([0.0, 0.1, 0.0, 0.01, 0.0, 0.0]), atol=1e-9)
    m.update(T, quality=0.0)  # a lost frame forgets the motion
    assert np.array_equal(m.velocity, np.zeros(6))


@requires_render
def test_options_off_reproduce_the_plain_method(scene):
    _, t, T, img = scene
    P = T.copy()
    P[:3, 3] += [0.01, -0.01, 0.01]
    out = []
    for cfg in (TrackerConfig(), TrackerConfig(motion_prediction=True, prediction_gain=0.0)):
        tr = Tracker(t, CAM, cfg)
        tr.reset(img, T)
        out.append([tr.track(img, P).T_camera_body for _ in range(3)])
    assert all(np.array_equal(a, b) for a, b in zip(*out))


@requires_render
def test_background_only_frame_is_flagged_lost(scene):
    from rbot.bench.sequence import MovingBackground

    _, t, T, img = scene
    tr = Tracker(t, CAM)
    tr.reset(img, T)
    assert not tr.track(img, T).lost
    empty = MovingBackground(CAM, 2, seed=0).frame(0)  # the same photograph without the object
    res = tr.track(empty, T)
    assert res.lost and res.confidence < TrackerConfig().lost_threshold
    assert np.all(np.isfinite(res.T_camera_body))


@requires_render
@pytest.mark.parametrize("displacement", ["rotation", "translation"])
def test_recovery_beyond_the_basin(scene, displacement):
    """The object turns 30 deg out of the image plane or jumps 8 cm between frames: the plain
    tracker loses it, recovery finds it."""
    from rbot.geometry import exp_so3

    body, t, T, img = scene
    T2 = T.copy()
    if displacement == "rotation":
        T2[:3, :3] = exp_so3(np.array([0.0, 1.0, 0.0]) * np.radians(30)) @ T[:3, :3]
    else:
        T2[:3, 3] += [0.08, 0.0, 0.0]
    img2 = render_over_photo([body], [T2])
    results = {}
    for recovery in (False, True):
        tr = Tracker(t, CAM, TrackerConfig(recovery=recovery))
        tr.reset(img, T)
        tr.track(img, T)
        res = tr.track(img2, T)
        results[recovery] = (res, pose_errors(res.T_camera_body, T2))
    plain, rec = results[False], results[True]
    assert plain[1][0] > 0.02 or plain[1][1] > 5  # outside the normal basin
    assert rec[0].recovered and not rec[0].lost
    assert rec[1][0] < 0.005 and rec[1][1] < 1.0, rec[1]


def test_a_refinement_of_the_same_frame_is_not_motion(scene):
    """issue 12: rbot track refines frame 0 after the reset; the constant-velocity model must not take
    that refinement for motion (it extrapolated it, starting frame 1 9 deg off on real frames)."""
    from rbot.geometry import exp_so3

    body, t, T, frame = scene
    T0 = T.copy()
    T0[:3, :3] = exp_so3(np.array([0.0, 0.03, 0.0])) @ T[:3, :3]  # a start 1.7 deg and 8 mm off
    T0[:3, 3] += [0.008, 0.0, 0.0]
    tr = Tracker(t, CAM, TrackerConfig(motion_prediction=True))
    tr.reset(frame, T0)
    refined = tr.refine(frame, T0)
    assert not refined.lost and np.abs(refined.T_camera_body - T0).max() > 1e-4  # the pose was refined
    assert np.array_equal(tr.motion.velocity, np.zeros(6))
    assert np.allclose(tr.motion.predict(refined.T_camera_body), refined.T_camera_body)
    plain = Tracker(t, CAM, TrackerConfig(motion_prediction=True))
    plain.reset(frame, T0)
    moved = plain.track(frame, T0)  # the same call as track(): the refinement becomes a velocity
    assert np.abs(plain.motion.velocity).max() > 1e-3 and not np.allclose(plain.motion.predict(moved.T_camera_body),
                                                                          moved.T_camera_body)
