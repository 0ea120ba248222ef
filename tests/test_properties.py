"""Property-based tests: whatever frame and pose come in, the tracker returns a finite rigid pose
or raises rbot.InputError, nothing else."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rbot import InputError, Intrinsics, Tracker
from rbot.geometry import check_pose, exp_so3

CAM = Intrinsics(160.0, 160.0, 79.5, 63.5, 160, 128)


@pytest.fixture(scope="module")
def tracker(templates_cache):
    _, t = templates_cache("house", n_divides=1, n_points=60)
    from rbot import TrackerConfig

    return t, TrackerConfig(lines=dict(n_lines=60))


poses = st.builds(
    lambda w, t: (w, t),
    st.lists(st.floats(-4, 4), min_size=3, max_size=3),
    st.lists(st.floats(-3, 3), min_size=2, max_size=2).flatmap(
        lambda xy: st.floats(-2, 20).map(lambda z: [xy[0], xy[1], z])),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(pose=poses, seed=st.integers(0, 2**31 - 1), kind=st.sampled_from(["noise", "flat", "white", "black"]))
def test_never_nan_never_crash(tracker, pose, seed, kind):
    t, cfg = tracker
    rng = np.random.default_rng(seed)
    frame = {"noise": lambda: rng.integers(0, 256, (128, 160, 3), dtype=np.uint8),
             "flat": lambda: np.full((128, 160, 3), rng.integers(0, 256), np.uint8),
             "white": lambda: np.full((128, 160, 3), 255, np.uint8),
             "black": lambda: np.zeros((128, 160, 3), np.uint8)}[kind]()
    T = np.eye(4)
    T[:3, :3] = exp_so3(np.array(pose[0]))
    T[:3, 3] = pose[1]
    tr = Tracker(t, CAM, cfg)
    for _ in range(2):
        res = tr.track(frame, T)
        out = check_pose(res.T_camera_body)  # finite, rigid (raises otherwise)
        assert 0.0 <= res.confidence <= 1.0 and res.n_valid_lines >= 0
        if res.lost and res.n_valid_lines < cfg.lines.min_valid_lines:
            assert np.array_equal(out, T)
        T = out


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(shape=st.lists(st.integers(0, 200), min_size=1, max_size=4),
       dtype=st.sampled_from([np.uint8, np.uint16, np.float32, np.float64, np.int64, bool]))
def test_bad_frames_raise_input_error(tracker, shape, dtype):
    t, cfg = tracker
    frame = np.zeros(shape, dtype=dtype)
    ok = frame.dtype == np.uint8 and frame.shape == (128, 160, 3)
    tr = Tracker(t, CAM, cfg)
    T = np.eye(4)
    T[2, 3] = 0.6
    if ok:
        tr.track(frame, T)
    else:
        with pytest.raises(InputError):
            tr.track(frame, T)
