import numpy as np
import pytest
from conftest import render_over_photo, requires_render
from test_tracker import _pose

from rbot import RBOT_INTRINSICS, Tracker, TrackerConfig
from rbot.bench.metrics import pose_errors
from rbot.geometry import exp_se3
from rbot.motion import ConstantVelocity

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


def test_damped_prediction_is_the_fraction_of_the_twist():
    """The confident path (T_k T_{k-1}^-1 T_k, no log/exp) and the damped one (exp of a fraction of
    the twist) are the same motion model: quality 1 equals exp(log), quality 0.5 half the twist."""
    xi = np.array([0.03, -0.02, 0.05, 0.01, -0.004, 0.02])
    T0 = _pose([0.3, 0.2, 0.1], [0.0, 0.0, 0.7])
    for q, gain in ((1.0, 1.0), (0.5, 1.0), (1.0, 0.5), (0.8, 1.25)):
        m = ConstantVelocity(gain)
        m.update(T0)
        m.update(T0 @ exp_se3(xi), quality=q)
        assert np.allclose(m.velocity, q * xi, atol=1e-12)
        assert np.allclose(m.predict(T0), T0 @ exp_se3(gain * q * xi), atol=1e-12)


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
    for cfg in (TrackerConfig(), TrackerConfig(motion=dict(prediction=True, gain=0.0))):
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
    assert res.lost and res.confidence < TrackerConfig().confidence.lost_threshold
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
        tr = Tracker(t, CAM, TrackerConfig(recovery=dict(enabled=recovery)))
        tr.reset(img, T)
        tr.track(img, T)
        res = tr.track(img2, T)
        results[recovery] = (res, pose_errors(res.T_camera_body, T2))
    plain, rec = results[False], results[True]
    assert plain[1][0] > 0.02 or plain[1][1] > 5  # outside the normal basin
    assert rec[0].recovered and not rec[0].lost
    assert rec[1][0] < 0.005 and rec[1][1] < 1.0, rec[1]


def test_a_refinement_of_the_same_frame_is_not_motion(scene):
    """Rbot track refines frame 0 after the reset; the constant-velocity model must not take
    that refinement for motion (it extrapolated it, starting frame 1 9 deg off on real frames)."""
    from rbot.geometry import exp_so3

    body, t, T, frame = scene
    T0 = T.copy()
    T0[:3, :3] = exp_so3(np.array([0.0, 0.03, 0.0])) @ T[:3, :3]  # a start 1.7 deg and 8 mm off
    T0[:3, 3] += [0.008, 0.0, 0.0]
    tr = Tracker(t, CAM, TrackerConfig(motion=dict(prediction=True)))
    tr.reset(frame, T0)
    refined = tr.refine(frame, T0)
    assert not refined.lost and np.abs(refined.T_camera_body - T0).max() > 1e-4  # the pose was refined
    assert np.array_equal(tr.motion.velocity, np.zeros(6))
    assert np.allclose(tr.motion.predict(refined.T_camera_body), refined.T_camera_body)
    plain = Tracker(t, CAM, TrackerConfig(motion=dict(prediction=True)))
    plain.reset(frame, T0)
    moved = plain.track(frame, T0)  # the same call as track(): the refinement becomes a velocity
    assert np.abs(plain.motion.velocity).max() > 1e-3 and not np.allclose(plain.motion.predict(moved.T_camera_body),
                                                                          moved.T_camera_body)


@requires_render
def test_normalised_confidence_stays_above_the_threshold_on_noisy_frames(scene):
    """On frames blurred and then hit by noise of 25 grey levels, the plain confidence at the
    right pose falls (toward the lost threshold); the normalised one, divided by what the colour model
    itself can separate, stays above the threshold at every right pose."""
    import cv2

    body, t, T, img = scene
    rng = np.random.default_rng(5)

    def noisy():
        b = cv2.GaussianBlur(img, (0, 0), 1.0).astype(np.float32)
        return np.clip(b + rng.normal(0, 25, img.shape), 0, 255).astype(np.uint8)

    frames = [noisy() for _ in range(6)]
    conf = {}
    for name, cfg in (("plain", TrackerConfig()),
                      ("normalised", TrackerConfig(confidence=dict(normalised=True), histograms=dict(n_bins=16)))):
        tr = Tracker(t, CAM, cfg)
        tr.reset(frames[0], T)
        conf[name] = [tr.track(f, T).confidence for f in frames[1:]]
    assert min(conf["normalised"]) > TrackerConfig().confidence.lost_threshold
    assert np.mean(conf["normalised"]) > np.mean(conf["plain"]) + 0.1, conf


@requires_render
def test_reference_separability_keeps_a_contaminated_colour_model_lost(scene):
    """A track that has drifted 3 cm off and keeps updating the colour model there teaches
    it the background as body; normalised by the model's current separability, the confidence of
    the wrong pose climbs back above the lost threshold within ten frames (the loss hides itself);
    normalised by the separability the model had when it was initialised, it stays far below."""
    body, t, T, img = scene
    T_wrong = T.copy()
    T_wrong[0, 3] += 0.03
    conf = {}
    for ref in (False, True):
        tr = Tracker(t, CAM, TrackerConfig(confidence=dict(normalised=True, reference_separability=ref),
                                           histograms=dict(n_bins=16)))
        tr.reset(img, T)
        conf[ref] = []
        for _ in range(10):
            conf[ref].append(tr.evaluate(img, T_wrong, T_wrong, 0)[0].confidence)
            tr.update_colour_model(img, T_wrong)
    lost = TrackerConfig().confidence.lost_threshold
    assert conf[False][-1] > lost, conf
    assert max(conf[True]) < 0.6 * lost, conf
    tr.reset()  # reset forgets the reference with the model
    assert tr._separability_ref is None


def test_image_motion_in_pixels():
    """A shift of the origin by 1 cm sideways at 0.5 m is fx * 0.02 px; a turn of 0.1 rad of a body
    of radius 0.1 m adds 0.1 * 0.1 * fx / 0.5 px; behind the camera it is infinite."""
    from rbot.motion import image_motion_px

    T = _pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.5])
    moved = T.copy()
    moved[:3, 3] += [0.01, 0.0, 0.0]
    assert abs(image_motion_px(T, moved, 0.1, CAM) - CAM.fx * 0.02) < 1e-9
    turned = _pose([0.0, 0.1, 0.0], [0.0, 0.0, 0.5])
    assert abs(image_motion_px(T, turned, 0.1, CAM) - 0.1 * 0.1 * max(CAM.fx, CAM.fy) / 0.5) < 1e-9
    behind = T.copy()
    behind[2, 3] = -0.5
    assert image_motion_px(T, behind, 0.1, CAM) == float("inf")


def test_fast_motion_frames_take_the_wide_basin(scene):
    """With motion.fast_px set, a frame whose prediction moves the body by more than that is tracked
    with the wide scales and more iterations; a slow one, the given pose and a refinement are not."""
    body, t, T, frame = scene
    cfg = TrackerConfig(motion=dict(prediction=True, fast_px=30.0))
    tr = Tracker(t, CAM, cfg)
    slow, fast = T.copy(), T.copy()
    slow[:3, 3] += [0.002, 0.0, 0.0]   # ~2 px at 0.6 m
    fast[:3, 3] += [0.04, 0.0, 0.0]    # ~43 px
    assert tr.method.for_frame(T, slow) is tr.method
    wide = tr.method.for_frame(T, fast)
    assert (wide.config.lines.scales == cfg.motion.fast_scales == (9, 7, 5, 2, 1)
            and wide.config.optimizer.n_corr_iterations == 12)
    assert tr.method.for_frame(T, T) is tr.method and tr.method.for_frame(T, fast) is wide  # made once
    plain = Tracker(t, CAM, TrackerConfig(motion=dict(prediction=True)))
    assert plain.method.for_frame(T, fast).config.lines.scales == (5, 2, 2, 1)
    for bad in (dict(fast_px=-1.0), dict(fast_scales=(0, 2)), dict(fast_iterations=0)):
        with pytest.raises(Exception, match="motion.fast_"):
            TrackerConfig(motion=bad)


def test_restart_tracks_a_doubtful_frame_again_from_the_given_pose(scene):
    """restart.threshold: a velocity learnt from a wrong jump (60 deg about the line of sight)
    sends the prediction far off and the frame ends doubtful; tracked again from the pose given it
    comes back to the truth. Without the option the same frame stays off; a frame that ends above
    the threshold (a 4 cm jump the iterations undo) is the same with and without it."""
    from rbot.geometry import exp_so3

    body, t, T, frame = scene
    z = T[:3, 3] / np.linalg.norm(T[:3, 3])
    roll, shift = T.copy(), T.copy()
    roll[:3, :3] = exp_so3(z * np.radians(60.0)) @ T[:3, :3]
    shift[0, 3] += 0.04
    out = {}
    for jump, thr in (("roll", 0.0), ("roll", 0.85), ("shift", 0.0), ("shift", 0.5)):
        tr = Tracker(t, CAM, TrackerConfig(motion=dict(prediction=True), restart=dict(threshold=thr)))
        tr.reset(frame, T)
        tr.motion.update(T)
        tr.motion.update(roll if jump == "roll" else shift)  # the velocity, applied again to the pose given
        out[jump, thr] = tr.track(frame, T)
    assert pose_errors(out["roll", 0.0].T_camera_body, T)[1] > 10.0 and out["roll", 0.0].confidence < 0.85
    e_t, e_r = pose_errors(out["roll", 0.85].T_camera_body, T)
    assert e_t < 0.01 and e_r < 1.0 and out["roll", 0.85].confidence >= 0.85, (e_t, e_r)
    assert out["shift", 0.0].confidence >= 0.5
    assert np.array_equal(out["shift", 0.0].T_camera_body, out["shift", 0.5].T_camera_body)
    with pytest.raises(Exception, match="restart.threshold"):
        TrackerConfig(restart=dict(threshold=-0.1))


def test_search_here_finds_a_flipped_track_again(scene):
    """search.every: a track that ends turned 120 deg out of the image plane (the flips seen on the
    L-bracket and the house, confident enough not to be lost) is searched at its own position with
    the box start's rotation grid and comes back to the truth, flagged recovered, its velocity
    dropped; without the option it stays off; at the truth the search changes nothing."""
    from rbot.geometry import exp_so3

    body, t, T, frame = scene
    flipped = T.copy()
    flipped[:3, :3] = exp_so3(np.array([0.0, 1.0, 0.0]) * np.radians(120.0)) @ T[:3, :3]
    out = {}
    for every, start in ((0, flipped), (1, flipped), (0, T), (1, T)):
        tr = Tracker(t, CAM, TrackerConfig(motion=dict(prediction=True), search=dict(every=every, below=1.0)))
        tr.reset(frame, T)
        out[every, start is T] = (tr.track(frame, start), tr)
    off, _ = out[0, False]
    assert pose_errors(off.T_camera_body, T)[1] > 20.0 and not off.recovered
    found, tr = out[1, False]
    e_t, e_r = pose_errors(found.T_camera_body, T)
    assert e_t < 0.01 and e_r < 2.0 and found.recovered, (e_t, e_r)
    assert np.array_equal(tr.motion.velocity, np.zeros(6))
    assert np.array_equal(out[0, True][0].T_camera_body, out[1, True][0].T_camera_body)
    # a lost frame is left to the recovery when it is on (its cost stays bounded)
    from rbot.recovery import search_here

    rec = Tracker(t, CAM, TrackerConfig(motion=dict(prediction=True), recovery=dict(enabled=True),
                                        search=dict(every=1, below=1.0)))
    rec.reset(frame, T)
    lost = tr.evaluate(frame, flipped, flipped, 0)
    lost[0].lost = True
    kept = search_here(rec, frame, flipped, *lost)
    assert kept[0] is lost[0] and kept[1] is lost[1]
    assert search_here(tr, frame, flipped, *lost)[0].recovered  # without recovery it searches
    with pytest.raises(Exception, match="search.every"):
        TrackerConfig(search=dict(every=-1))
    with pytest.raises(Exception, match="search.below"):
        TrackerConfig(search=dict(below=2.0))
