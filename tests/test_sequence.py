import numpy as np
import pytest
from conftest import MESHES, requires_render

from rbot import Body, Intrinsics
from rbot.bench.dataset import RbotDataset
from rbot.bench.sequence import (
    OCCLUDER_DISTANCE_M,
    MovingBackground,
    SequenceSpec,
    motion_statistics,
    occluder_trajectory,
    random_trajectory,
    write_sequence,
)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_trajectory_has_rbot_statistics(seed):
    P = random_trajectory(1001, seed=seed, diameter=0.2)
    st = motion_statistics(P, 0.2)
    assert abs(st["translation_mm"]["mean"] - 15.6) < 1.0
    assert abs(st["rotation_deg"]["mean"] - 7.1) < 0.3
    assert 20 < st["translation_mm"]["p95"] < 30 and 10 < st["rotation_deg"]["p95"] < 14
    lo, hi = st["depth_m"]
    assert 0.45 <= lo < 0.5 and 1.0 < hi <= 1.08
    assert 0.03 <= st["border_fraction"] <= 0.07
    R = P[:, :3, :3]
    assert np.allclose(np.einsum("nji,njk->nik", R, R), np.eye(3), atol=1e-9)


def test_trajectory_is_seeded():
    assert np.array_equal(random_trajectory(50, seed=3), random_trajectory(50, seed=3))
    assert not np.allclose(random_trajectory(50, seed=3), random_trajectory(50, seed=4))


def test_occluder_circles_nearer_the_camera():
    target = random_trajectory(300, seed=0)
    occ = occluder_trajectory(target, seed=1)
    d = np.linalg.norm(occ[:, :3, 3] - target[:, :3, 3], axis=1)
    assert np.allclose(d, OCCLUDER_DISTANCE_M)
    assert (occ[:, 2, 3] < target[:, 2, 3]).all()


def test_background_moves_smoothly():
    cam = Intrinsics(200, 200, 79.5, 63.5, 160, 128)
    bg = MovingBackground(cam, 20, seed=0, photo=False)
    a, b, c = bg.frame(0).astype(float), bg.frame(1).astype(float), bg.frame(15).astype(float)
    assert bg.source == "procedural" and a.shape == (128, 160, 3)
    assert 0 < np.abs(a - b).mean() < np.abs(a - c).mean()


@requires_render
def test_written_sequence_reads_back_and_ground_truth_lines_up(tmp_path, templates_cache):
    cam = Intrinsics(325.0, 323.6, 161.9, 128.4, 320, 256)  # RBOT's camera at half size
    body, templates = templates_cache("drill")
    occluder = Body.from_file(MESHES / "lbracket.obj", 1.0)
    spec = SequenceSpec(n_frames=6, seed=5, intrinsics=cam, blur_sigma=0.0, photo_background=False)
    root = write_sequence(tmp_path / "seq", {"drill": body}, occluder, spec, progress=False)
    ds = RbotDataset(root)
    assert ds.n_frames == 6 and ds.objects == ["drill"]
    assert ds.camera == cam  # cx, cy written with +0.5, read back with -0.5
    bg = MovingBackground(cam, 6, seed=5, photo=False)
    hits = []
    for i in range(6):
        frame = ds.frame("drill", "a_regular", i)
        mask = (frame != bg.frame(i)).any(axis=2)
        T = ds.poses_first[i]
        v = templates.closest_view(T)
        X = templates.centers[v] @ T[:3, :3].T + T[:3, 3]
        n = (templates.normals[v] @ T[:3, :3].T)[:, :2]
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        uv = cam.project(X)
        for sign, want in ((-1.5, True), (1.5, False)):
            q = np.floor(uv + sign * n + 0.5).astype(int)
            ok = (q[:, 0] >= 0) & (q[:, 0] < cam.width) & (q[:, 1] >= 0) & (q[:, 1] < cam.height)
            hits.append(mask[q[ok, 1], q[ok, 0]] == want)
    # contour points of the ground-truth pose sit on the rendered silhouette (1.5 px either side)
    assert np.concatenate(hits).mean() > 0.97
    # re-running skips frames already written
    before = (root / "drill" / "frames" / "a_regular0003.png").stat().st_mtime_ns
    write_sequence(root, {"drill": body}, occluder, spec, progress=False)
    assert (root / "drill" / "frames" / "a_regular0003.png").stat().st_mtime_ns == before
    noisy = ds.frame("drill", "c_noisy", 2).astype(float)
    dyn = ds.frame("drill", "b_dynamiclight", 2).astype(float)
    assert 15 < np.abs(noisy - dyn).mean() < 30


def test_noise_order_and_level(tmp_path):
    from conftest import osmesa_available

    if not osmesa_available():
        pytest.skip("OSMesa is not installed")
    from conftest import MESHES

    from rbot import Body, Intrinsics
    from rbot.bench.dataset import RbotDataset
    from rbot.bench.sequence import SequenceSpec, write_sequence
    from rbot.errors import InputError

    cam = Intrinsics(160.0, 160.0, 79.5, 63.5, 160, 128)
    body = Body.from_file(MESHES / "house.obj", 1.0)
    occ = Body.from_file(MESHES / "lbracket.obj", 1.0)
    frames = {}
    for name, kw in (("clean", dict(noise_sigma=0.0)), ("after", dict(noise_sigma=25.0)),
                     ("before", dict(noise_sigma=25.0, noise_order="blur_then_noise"))):
        root = tmp_path / name
        write_sequence(root, {"house": body}, occ, SequenceSpec(n_frames=2, variants=("c_noisy", "b_dynamiclight"),
                                                                 intrinsics=cam, blur_sigma=1.0, **kw), progress=False)
        ds = RbotDataset(root)
        frames[name] = (ds.frame("house", "c_noisy", 1).astype(float),
                        ds.frame("house", "b_dynamiclight", 1).astype(float))
    assert np.abs(frames["clean"][0] - frames["clean"][1]).max() <= 1  # sigma 0: no noise
    resid = {k: (v[0] - frames["clean"][1]).std() for k, v in frames.items() if k != "clean"}
    assert resid["before"] > 20 > resid["after"] > 5  # noise on top stays sharp; blurred noise is weaker
    with pytest.raises(InputError, match="noise_order"):
        SequenceSpec(noise_order="sideways")
