import numpy as np
import pytest
from conftest import ZERO_DEG

from rbot.bench.metrics import (
    add_error,
    adds_error,
    opt_auc,
    pose_errors,
    rbot_success,
    rotation_error_deg,
    translation_error_m,
)
from rbot.geometry import exp_so3


def _T(w=(0, 0, 0), t=(0, 0, 0)):
    T = np.eye(4)
    T[:3, :3] = exp_so3(np.asarray(w, float))
    T[:3, 3] = t
    return T


def test_errors_hand_computed():
    assert rotation_error_deg(exp_so3([0, 0, np.radians(30)]), np.eye(3)) == pytest.approx(30.0)
    assert translation_error_m([0.03, 0.04, 0], [0, 0, 0]) == pytest.approx(0.05)
    et, er = pose_errors(_T((0.1, 0, 0), (0, 0, 1)), _T((0, 0, 0), (0, 0, 1.01)))
    assert et == pytest.approx(0.01) and er == pytest.approx(np.degrees(0.1))


def test_rbot_success_thresholds():
    gt = _T(t=(0, 0, 0.8))
    assert rbot_success(_T(t=(0.0499, 0, 0.8)), gt)
    assert not rbot_success(_T(t=(0.0501, 0, 0.8)), gt)
    assert rbot_success(_T(w=(np.radians(4.99), 0, 0), t=(0, 0, 0.8)), gt)
    assert not rbot_success(_T(w=(np.radians(5.01), 0, 0), t=(0, 0, 0.8)), gt)
    assert not rbot_success(_T(t=(0.021, 0, 0.8)), gt, 0.02, 2.0)


def test_add_and_adds():
    verts = np.array([[0.1, 0, 0], [-0.1, 0, 0], [0, 0.1, 0], [0, -0.1, 0]])
    gt = _T(t=(0, 0, 1))
    shifted = _T(t=(0.01, 0, 1))
    assert add_error(shifted, gt, verts) == pytest.approx(0.01)
    flipped = _T(w=(0, 0, np.pi), t=(0, 0, 1))  # a symmetric point set rotated by 180 deg
    assert add_error(flipped, gt, verts) == pytest.approx(0.15, abs=0.06)
    assert adds_error(flipped, gt, verts) == pytest.approx(0.0, abs=1e-9)


def test_opt_auc():
    d = 0.1
    assert opt_auc(np.zeros(10), d) == pytest.approx(20.0)
    assert opt_auc(np.full(10, 1.0), d) == pytest.approx(0.0)
    # error of 0.1 d: thresholds (j + 0.5) * 0.0002 >= 0.01 for j >= 50 -> 50 of 100 succeed
    assert opt_auc(np.full(4, 0.01), d) == pytest.approx(10.0)


def test_symmetric_rotation_error_ignores_the_axis():
    from rbot.bench.metrics import symmetric_rotation_error_deg
    from rbot.geometry import exp_so3

    R = exp_so3(np.array([0.3, -0.2, 0.5]))
    about_axis = R @ exp_so3(np.array([0.0, 0.0, 1.2]))  # 69 deg about the body z axis
    assert symmetric_rotation_error_deg(about_axis, R, [0, 0, 1]) < ZERO_DEG  # conftest: arccos at rounding
    tilted = R @ exp_so3(np.array([np.radians(7.0), 0.0, 0.0]))
    assert abs(symmetric_rotation_error_deg(tilted, R, [0, 0, 1]) - 7.0) < 1e-6


def test_symmetric_pose_errors_turn_the_truth_about_the_axis_line():
    """A body turned about a symmetry line that misses its origin (the bundled mug: its cylinder's
    axis is 24.65 mm from the middle of its box) is at a pose equal to the truth: no translation
    error once the line is given, 2 r sin(theta / 2) when it is taken through the origin; a real
    shift or tilt still counts; random rotations agree with a brute-force search over the angle."""
    from rbot.bench.metrics import symmetric_pose_errors
    from rbot.geometry import exp_so3

    T = np.eye(4)
    T[:3, :3] = exp_so3(np.array([0.3, -0.2, 0.5]))
    T[:3, 3] = [0.05, -0.02, 0.6]
    c = np.array([-0.02465, 0.0, 0.0])
    theta = np.radians(100.0)
    S = exp_so3(np.array([0.0, 0.0, theta]))
    turned = T.copy()
    turned[:3, :3] = T[:3, :3] @ S
    turned[:3, 3] = T[:3, 3] + T[:3, :3] @ (c - S @ c)
    e_t, e_r = symmetric_pose_errors(turned, T, [0, 0, 1], c)
    assert e_t < 1e-12 and e_r < ZERO_DEG
    e_t0, _ = symmetric_pose_errors(turned, T, [0, 0, 1])
    assert e_t0 == pytest.approx(2 * 0.02465 * np.sin(theta / 2))
    shifted = turned.copy()
    shifted[:3, 3] += [0.0, 0.03, 0.0]
    assert symmetric_pose_errors(shifted, T, [0, 0, 1], c)[0] == pytest.approx(0.03)
    rng = np.random.default_rng(0)
    grid = np.linspace(-np.pi, np.pi, 7201)
    for _ in range(20):
        E = T.copy()
        E[:3, :3] = T[:3, :3] @ exp_so3(rng.normal(size=3))
        E[:3, 3] += rng.normal(scale=0.02, size=3)
        a = grid[np.argmin([np.linalg.norm(E[:3, :3] - T[:3, :3] @ exp_so3(np.array([0.0, 0.0, g]))) for g in grid])]
        t_sym = T[:3, 3] + T[:3, :3] @ (c - exp_so3(np.array([0.0, 0.0, a])) @ c)
        assert symmetric_pose_errors(E, T, [0, 0, 1], c)[0] == pytest.approx(np.linalg.norm(E[:3, 3] - t_sym), abs=1e-4)


def test_a_discrete_symmetry_forgives_only_its_own_turns():
    """A body of order 2 about z (the shampoo bottle: its flat section repeats every 180 deg, not at
    every angle): the truth turned by 180 deg about the line is no error, by 90 deg it is 90 deg,
    and a small error on top of the turn is that error; the continuous rule forgave all three."""
    from rbot.bench.metrics import pose_errors, symmetric_pose_errors
    from rbot.geometry import exp_so3

    T = np.eye(4)
    T[:3, :3] = exp_so3(np.array([0.2, 0.4, -0.1]))
    T[:3, 3] = [0.01, 0.02, 0.5]
    c = np.array([0.004, -0.003, 0.0])

    def turned(deg, extra=None):
        extra = np.zeros(3) if extra is None else extra
        S = exp_so3(np.array([0.0, 0.0, np.radians(deg)]))
        E = T.copy()
        E[:3, :3] = T[:3, :3] @ S @ exp_so3(extra)
        E[:3, 3] = T[:3, 3] + T[:3, :3] @ (c - S @ c)
        return E

    e_t, e_r = symmetric_pose_errors(turned(180.0), T, [0, 0, 1], c, order=2)
    assert e_t < 1e-12 and e_r < ZERO_DEG
    assert symmetric_pose_errors(turned(90.0), T, [0, 0, 1], c, order=2)[1] == pytest.approx(90.0)
    assert symmetric_pose_errors(turned(90.0), T, [0, 0, 1], c)[1] < ZERO_DEG  # what the continuous rule said
    extra = np.radians(3.0) * np.array([1.0, 0.0, 0.0])
    assert symmetric_pose_errors(turned(180.0, extra), T, [0, 0, 1], c, order=2)[1] == pytest.approx(3.0)
    assert symmetric_pose_errors(turned(0.0, extra), T, [0, 0, 1], c, order=2) == pytest.approx(
        pose_errors(turned(0.0, extra), T))


def test_parse_symmetry_with_a_point_on_the_axis():
    from rbot.cli.evaluate import parse_symmetry
    from rbot.errors import InputError

    assert parse_symmetry(["mug=z@-0.02465,0,0", "bottle=0,0,2", "schauma=z:2", "cup=y@0,0.01,0:4"]) == {
        "mug": ((0.0, 0.0, 1.0), (-0.02465, 0.0, 0.0), 0), "bottle": ((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), 0),
        "schauma": ((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), 2), "cup": ((0.0, 1.0, 0.0), (0.0, 0.01, 0.0), 4)}
    for bad in ("mug", "mug=z@1,2", "mug=z@a,b,c", "mug=0,0,0", "mug=z@nan,0,0", "mug=z:1", "mug=z:-2", "mug=z:two"):
        with pytest.raises(InputError, match="symmetry"):
            parse_symmetry([bad])


def test_silhouette_iou_by_ray_casting():
    import trimesh

    from rbot import Intrinsics
    from rbot.bench.metrics import silhouette_iou

    cam = Intrinsics(500.0, 500.0, 159.5, 119.5, 320, 240)
    box = trimesh.creation.box([0.1, 0.1, 0.1])
    T = np.eye(4)
    T[2, 3] = 1.0
    assert silhouette_iou(box.ray, T, T, box.vertices, cam, stride=1) == 1.0
    S = T.copy()
    S[0, 3] = 0.05  # half a box to the side: IoU = 1/3 (front faces 50 px wide, shifted 25 px)
    assert abs(silhouette_iou(box.ray, S, T, box.vertices, cam, stride=1) - 1 / 3) < 0.03
    far = T.copy()
    far[0, 3] = 0.5
    assert silhouette_iou(box.ray, far, T, box.vertices, cam, stride=1) == 0.0
    behind = T.copy()
    behind[2, 3] = -1.0
    assert np.isnan(silhouette_iou(box.ray, behind, behind, box.vertices, cam))


def test_dense_contrast_of_a_painted_box():
    import trimesh

    from rbot import Intrinsics
    from rbot.bench.metrics import dense_contrast

    cam = Intrinsics(500.0, 500.0, 159.5, 119.5, 320, 240)
    box = trimesh.creation.box([0.1, 0.1, 0.1])
    T = np.eye(4)
    T[2, 3] = 1.05  # the front face at 1 m: 50 px square centred on the principal point
    frame = np.zeros((240, 320, 3), np.uint8)
    frame[..., 2] = 255
    frame[95:145, 135:185] = (255, 0, 0)  # painted by hand, not by ray casting
    red = lambda rgb: (rgb[:, 0] > 128).astype(float)  # noqa: E731  the posterior of a perfect colour model
    assert dense_contrast(box.ray, T, box.vertices, cam, red, frame, stride=1) > 0.95
    S = T.copy()
    S[0, 3] = 0.025  # a quarter of the box to the side: a quarter of the silhouette on blue
    assert 0.5 < dense_contrast(box.ray, S, box.vertices, cam, red, frame, stride=1) < 0.8
    far = T.copy()
    far[0, 3] = 0.1  # beside the red square: the silhouette all blue, red in the margin outside it
    assert dense_contrast(box.ray, far, box.vertices, cam, red, frame, stride=1) < -0.1
    behind = T.copy()
    behind[2, 3] = -1.0
    assert np.isnan(dense_contrast(box.ray, behind, box.vertices, cam, red, frame))


def test_failure_episodes_and_their_table():
    from rbot.bench.protocol import RunResult
    from rbot.bench.report import episode_counts, episode_table, failure_episodes

    assert failure_episodes([True, True]) == []
    assert failure_episodes([False, True, False, False, True, False]) == [(0, 1, True), (2, 2, True), (5, 1, False)]
    ok = [True] * 3 + [False] * 12 + [True] * 5 + [False] * 4 + [True] + [False] * 7
    pf = {"frame": list(range(1, len(ok) + 1)), "success": ok}
    a = RunResult("o", "a_regular", 1, len(ok), 0, 0, 0, 0, 0, 1, 1, float("nan"), per_frame=pf)
    # a body with an axis is judged by its symmetry-aware success: here every frame right
    b = RunResult("m", "a_regular", 1, 3, 0, 0, 0, 0, 0, 1, 1, float("nan"),
                  per_frame={"frame": [1, 2, 3], "success": [False] * 3, "success_sym": [True] * 3})
    assert episode_counts([a, b]) == {"o": ([12, 4], [7]), "m": ([], [])}
    table = episode_table([a, b])
    assert "| o | 3 | 2 | 1 | 8 / 12 | 1 (7) |" in table  # 3 losses, 2 found, 1 within 10 frames
    assert "| m | 0 | 0 | 0 | - | 0 |" in table and "| **all** | 3 | 2 | 1 | 8 / 12 | 1 (7) |" in table


def test_loss_table_counts():
    from rbot.bench.protocol import RunResult
    from rbot.bench.report import loss_counts, loss_table

    pf = {"frame": [1, 2, 3, 4, 5], "success": [True, True, False, False, False],
          "lost": [False, True, True, False, True], "iou": [0.95, 0.9, 0.2, 0.3, 0.9]}
    r = RunResult("o", "a_regular", 1, 5, 0.4, 0.4, 0, 0, 0, 1, 1, float("nan"), per_frame=pf)
    c = loss_counts([r])["o"]
    assert c.tolist() == [2, 1, 2, 1, 1, 1]  # 2 really wrong (1 flagged), 2 good (1 false alarm), 1 ambiguous
    assert "| o | 2 | 50.0 | 2 | 50.0 | 1 | 100.0 |" in loss_table([r])
