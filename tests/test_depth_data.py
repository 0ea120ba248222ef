"""RGB-D test data: the structured-light sensor model (rbot.bench.depth_sensor), the depth of the rendered
sequences in the BOP layout (rbot.bench.rgbd, `rbot render-sequence --depth`) and BopDataset's depth reader."""
import json
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import MESHES, requires_render

from rbot.bench.bop import BopDataset, decode_depth, encode_depth, write_depth, write_scene_info
from rbot.bench.dataset import Dataset, write_frame
from rbot.bench.depth_sensor import REALSENSE, simulate_depth
from rbot.camera import RBOT_INTRINSICS, Intrinsics
from rbot.errors import DatasetError, InputError

CAM = RBOT_INTRINSICS  # 640 x 512
SMALL = Intrinsics(300.0, 300.0, 159.5, 127.5, 320, 256)


def plane(distance, tilt_deg, cam=CAM, axis="y"):
    """(H, W) float32 depth of a plane `distance` away on the optical axis, its normal tilted by
    tilt_deg about the camera's y (or x) axis; and the angle (deg) between its normal and each ray."""
    t = np.radians(tilt_deg)
    n = np.array([np.sin(t), 0.0, np.cos(t)]) if axis == "y" else np.array([0.0, np.sin(t), np.cos(t)])
    u, v = np.meshgrid(np.arange(cam.width), np.arange(cam.height))
    r = np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones(u.shape)], axis=-1)
    nr = r @ n
    angle = np.degrees(np.arccos(np.abs(nr) / np.linalg.norm(r, axis=-1)))
    return (distance * n[2] / nr).astype(np.float32), angle


# ---------------------------------------------------------------------------------- the sensor model
@pytest.mark.parametrize("distance", [0.5, 1.0])
def test_axial_noise_follows_the_law_on_a_tilted_plane(distance):
    z, _ = plane(distance, 20.0)
    m = simulate_depth(z, CAM, np.random.default_rng(7))
    near = np.isfinite(m) & (np.abs(z - distance) < 0.02)
    res = (m - z)[near]
    assert near.sum() > 20000
    law = REALSENSE.sigma(distance)  # 1.22 mm at 0.5 m, 1.88 mm at 1.0 m
    assert abs(res.std() / law - 1) < 0.2, (res.std(), law)
    assert abs(res.mean()) < 0.1 * law


def test_dropouts_are_a_few_percent_and_quantised_to_1mm():
    z, _ = plane(0.8, 0.0)
    m = simulate_depth(z, CAM, 3)
    lost = np.isnan(m).mean()
    assert 0.01 < lost < 0.06, lost
    mm = m[np.isfinite(m)] * 1000
    assert np.abs(mm - np.rint(mm)).max() < 1e-3


def test_depth_discontinuities_get_a_band_of_no_return_on_the_far_side():
    z, _ = plane(0.6, 0.0)
    z[:, 320:] = 1.0  # a step of 0.4 m: columns 320.. are the far side
    nan = np.isnan(simulate_depth(z, CAM, 11)).mean(axis=0)
    assert nan[320:323].mean() > 0.4 and nan[320] > 0.6, nan[316:326]
    assert (nan[300:317] < 0.07).all() and (nan[326:345] < 0.07).all(), nan[300:345]
    band = np.isnan(simulate_depth(z, CAM, 12))[:, 318:327].sum(axis=1) - 0.03 * 9
    assert 1.0 < band.mean() < 4.0, band.mean()
    # no edge where the jump is small (a few mm on a continuous surface)
    z2, _ = plane(0.6, 0.0)
    z2[:, 320:] += 0.01
    assert np.isnan(simulate_depth(z2, CAM, 11))[:, 318:324].mean() < 0.07


def test_grazing_surfaces_give_no_return():
    z, angle = plane(0.8, 80.0)  # 54-106 deg from the rays across the image
    valid = np.isfinite(simulate_depth(z, CAM, 5))
    ok = np.isfinite(z) & (z > 0) & (z < 5.0)
    assert valid[ok & (angle > 77)].mean() < 0.02
    assert valid[ok & (angle < 72)].mean() > 0.9


def test_no_surface_is_nan_and_noise_none_is_exact():
    z, _ = plane(0.7, 15.0)
    z[:40] = 0.0
    z[40:60] = np.inf
    clean = simulate_depth(z, CAM, noise="none")
    assert clean.dtype == np.float32 and np.isnan(clean[:60]).all()
    np.testing.assert_array_equal(clean[60:], z[60:])
    noisy = simulate_depth(z, CAM, 1)
    assert np.isnan(noisy[:58]).all()  # nothing is invented where there is no surface
    with pytest.raises(InputError):
        simulate_depth(z, CAM, noise="kinect")
    with pytest.raises(InputError):
        simulate_depth(z[:100], CAM)


def test_the_sensor_is_seeded_and_fast():
    z, _ = plane(0.9, 30.0)
    a, b = simulate_depth(z, CAM, 42), simulate_depth(z, CAM, np.random.default_rng(42))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, simulate_depth(z, CAM, 43), equal_nan=True)
    best = np.inf
    for k in range(5):
        t0 = time.perf_counter()
        simulate_depth(z, CAM, k)
        best = min(best, time.perf_counter() - t0)
    assert best < 0.06, f"{1000 * best:.1f} ms for 640x512 (target < 30 ms on an idle core)"


# ---------------------------------------------------------------------------------- BOP depth files
def test_uint16_round_trip_is_exact_to_the_quantisation(tmp_path):
    z, _ = plane(1.2, 35.0)
    m = simulate_depth(z, CAM, 2)  # 1 mm steps, NaN holes
    write_depth(tmp_path / "d.png", m)
    import cv2

    raw = cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and raw.shape == m.shape
    back = decode_depth(raw, 0.1)
    np.testing.assert_array_equal(back, m)  # NaN where NaN, the same float32 elsewhere
    x = np.array([0.5, 0.12345678, 6.5535, 6.6, -1.0, np.nan, np.inf, 0.0], np.float32)
    v = encode_depth(x, 0.1)
    assert v.tolist()[2:] == [65535, 0, 0, 0, 0, 0]
    assert np.abs(decode_depth(v[:2], 0.1) - x[:2]).max() <= 0.05e-3 + 1e-7


def _bop_scene(root, n=2, size=(64, 48), depth_scale=0.1, depth=True):
    cam = Intrinsics(60.0, 60.0, size[0] / 2 - 0.5, size[1] / 2 - 0.5, *size)
    folder = root / "test" / "000001"
    P = np.tile(np.eye(4), (n, 1, 1))
    P[:, 2, 3] = 0.6
    write_scene_info(folder, cam, P, 1, depth_scale=depth_scale)
    for i in range(n):
        write_frame(folder / "rgb" / f"{i:06d}.png", np.zeros((size[1], size[0], 3), np.uint8))
        if depth:
            write_depth(folder / "depth" / f"{i:06d}.png", np.full((size[1], size[0]), 0.6 + 0.01 * i), depth_scale)
    return folder


def test_bop_depth_reader_and_its_errors(tmp_path):
    import cv2

    folder = _bop_scene(tmp_path / "a")
    ds = BopDataset(tmp_path / "a")
    assert ds.has_depth("obj_000001", "test/000001")
    z = ds.depth("obj_000001", "test/000001", 1)
    assert z.dtype == np.float32 and z.shape == (48, 64) and np.allclose(z, 0.61)
    # no depth_scale: 1.0 (1 mm units), as the BOP toolkit
    cams = json.loads((folder / "scene_camera.json").read_text())
    for c in cams.values():
        del c["depth_scale"]
    (folder / "scene_camera.json").write_text(json.dumps(cams))
    cv2.imwrite(str(folder / "depth" / "000000.png"), np.full((48, 64), 700, np.uint16))
    ds = BopDataset(tmp_path / "a")
    assert np.allclose(ds.depth("obj_000001", "test/000001", 0), 0.7)
    # a scene without depth/, and a layout without depth
    _bop_scene(tmp_path / "b", depth=False)
    assert not BopDataset(tmp_path / "b").has_depth("obj_000001", "test/000001")
    assert Dataset.has_depth(BopDataset(tmp_path / "b"), "obj_000001", "test/000001") is False
    # bad files
    d = folder / "depth"
    (d / "000001.png").unlink()
    with pytest.raises(DatasetError, match="not found"):
        ds.depth("obj_000001", "test/000001", 1)
    (d / "000001.png").write_bytes(b"not a png at all")
    with pytest.raises(DatasetError, match="cannot decode"):
        ds.depth("obj_000001", "test/000001", 1)
    cv2.imwrite(str(d / "000001.png"), np.zeros((48, 64), np.uint8))
    with pytest.raises(DatasetError, match="16 bits"):
        ds.depth("obj_000001", "test/000001", 1)
    cv2.imwrite(str(d / "000001.png"), np.zeros((48, 64, 3), np.uint16))
    with pytest.raises(DatasetError, match="3 channels"):
        ds.depth("obj_000001", "test/000001", 1)
    cv2.imwrite(str(d / "000001.png"), np.zeros((24, 32), np.uint16))
    with pytest.raises(DatasetError, match="32x24 but the colour frames are 64x48"):
        ds.depth("obj_000001", "test/000001", 1)
    cams["1"]["depth_scale"] = -0.1
    (folder / "scene_camera.json").write_text(json.dumps(cams))
    cv2.imwrite(str(d / "000001.png"), np.zeros((48, 64), np.uint16))
    with pytest.raises(DatasetError, match="depth_scale must be a positive number"):
        BopDataset(tmp_path / "a").depth("obj_000001", "test/000001", 1)


# ---------------------------------------------------------------------------------- rendered RGB-D sequences
def _bodies():
    from rbot.cli.common import centred_body

    return centred_body(MESHES / "house.obj", "m", True), centred_body(MESHES / "lbracket.obj", "m", True)


@requires_render
def test_rendered_rgbd_sequence_reads_back_with_depth(tmp_path):
    import cv2

    from rbot.bench.dataset import RbotDataset
    from rbot.bench.render import Renderer
    from rbot.bench.rgbd import write_rgbd_sequence
    from rbot.bench.sequence import MovingBackground, SequenceSpec, write_sequence

    body, occ = _bodies()
    spec = SequenceSpec(n_frames=3, seed=4, variants=("b_dynamiclight",), intrinsics=SMALL)
    write_rgbd_sequence(tmp_path / "n", {"house": body}, occ, spec, progress=False)
    write_rgbd_sequence(tmp_path / "c", {"house": body}, occ, spec, depth_noise="none", progress=False)
    write_sequence(tmp_path / "rbot", {"house": body}, occ, spec, progress=False)
    ds, clean, rbot = BopDataset(tmp_path / "n"), BopDataset(tmp_path / "c"), RbotDataset(tmp_path / "rbot")
    scene = "test/000012"  # object 1, variant 2
    assert ds.objects == ["obj_000001"] and ds.variants_of("obj_000001") == [scene] and ds.has_depth("obj_000001",
                                                                                                     scene)
    info = json.loads((tmp_path / "n" / "models" / "models_info.json").read_text())["1"]
    assert info["diameter"] == pytest.approx(1000 * body.diameter, rel=0.2) and info["symmetries_discrete"] == []
    cams = json.loads((tmp_path / "n" / scene / "scene_camera.json").read_text())
    assert cams["0"]["depth_scale"] == 0.1
    P = ds.poses_of("obj_000001", scene)
    np.testing.assert_allclose(P, rbot.poses_first, rtol=0, atol=1e-12)  # the RBOT layout's trajectory
    plane = MovingBackground(SMALL, 3, seed=4).depth(0)
    r = Renderer(SMALL, [body])
    for i in range(3):
        assert ds.frame("obj_000001", scene, i).shape == (256, 320, 3)
        np.testing.assert_array_equal(ds.frame("obj_000001", scene, i), clean.frame("obj_000001", scene, i))
        np.testing.assert_array_equal(ds.frame("obj_000001", scene, i), rbot.frame("house", "b_dynamiclight", i))
        truth = r.render([P[i]], masks=False).depth
        obj = truth > 0
        expect = np.where(obj, truth, plane)
        c = clean.depth("obj_000001", scene, i)
        assert np.abs(c - expect).max() <= 0.05e-3 + 1e-6  # the clean depth: the render, 0.1 mm units
        z = ds.depth("obj_000001", scene, i)
        assert obj.sum() > 500 and np.isfinite(z[obj]).mean() > 0.6
        both = obj & np.isfinite(z)
        err = np.abs(z - truth)[both]
        sigma = REALSENSE.sigma(P[i, 2, 3])
        assert np.median(err) < 2 * sigma and (err < 5 * sigma).mean() > 0.85
        bg = ~cv2.dilate(obj.view(np.uint8), np.ones((9, 9), np.uint8)).view(bool)  # beyond the lateral jitter
        assert np.isfinite(z[bg]).mean() > 0.9 and 1.2 < np.nanmin(z[bg]) and np.nanmax(z[bg]) < 4.5  # not empty
    r.close()


@requires_render
def test_render_sequence_depth_command(tmp_path, capsys):
    from rbot.bench.rgbd import scene_id
    from rbot.cli import main

    root = tmp_path / "rgbd"
    args = ["render-sequence", str(root), "--depth", "--frames", "3", "--variants", "a_regular", "d_occlusion",
            "--mesh", str(MESHES / "house.obj"), "--quiet", "--seed", "2"]
    assert main(args) == 0
    assert "BOP layout" in capsys.readouterr().out
    assert (scene_id(1, "a_regular"), scene_id(1, "d_occlusion"), scene_id(3, "c_noisy")) == (11, 14, 33)
    for s in ("000011", "000014"):
        for f in ("scene_camera.json", "scene_gt.json", "rgb/000002.png", "depth/000002.png"):
            assert (root / "test" / s / f).is_file()
    assert not (root / "poses_first.txt").exists()
    ds = BopDataset(root)
    assert ds.variants_of("obj_000001") == ["test/000011", "test/000014"]
    assert ds.mesh_path("obj_000001").name == "obj_000001.ply"
    scenes = json.loads((root / "rbot_scenes.json").read_text())["scenes"]
    assert scenes["test/000014"] == {"object": "house", "obj_id": 1, "variant": "d_occlusion"}
    # the occluder is in the depth (nearer than the body somewhere), not in the ground truth
    za, zd = ds.depth("obj_000001", "test/000011", 0), ds.depth("obj_000001", "test/000014", 0)
    assert (np.nan_to_num(za - zd, nan=0) > 0.05).sum() > 200
    # an input where the command writes is refused, the folder left as it was
    mesh = root / "models" / "obj_000001.ply"
    before = mesh.read_bytes()
    assert main(["render-sequence", str(root), "--depth", "--frames", "3", "--variants", "a_regular",
                 "--mesh", str(mesh), "--unit", "mm", "--quiet"]) == 1
    assert "would be replaced" in capsys.readouterr().err and mesh.read_bytes() == before
    with pytest.raises(SystemExit):
        main(["render-sequence", str(tmp_path / "x"), "--depth", "--depth-noise", "perfect"])
    capsys.readouterr()
    assert main(["render-sequence", str(tmp_path / "x"), "--depth-noise", "none", "--quiet"]) == 1
    assert "give --depth too" in capsys.readouterr().err
    assert not Path(tmp_path / "x").exists()


@requires_render
def test_an_interrupted_rgbd_rendering_resumes_and_another_one_starts_again(tmp_path):
    from rbot.bench.rgbd import write_rgbd_sequence
    from rbot.bench.sequence import SequenceSpec

    body, occ = _bodies()
    spec = SequenceSpec(n_frames=2, seed=1, variants=("a_regular",), intrinsics=SMALL, photo_background=False)
    root = write_rgbd_sequence(tmp_path / "r", {"house": body}, occ, spec, progress=False)
    d0, d1 = root / "test" / "000011" / "depth" / "000000.png", root / "test" / "000011" / "depth" / "000001.png"
    first, stamp = d1.read_bytes(), d0.stat().st_mtime_ns
    d1.unlink()  # interrupted before frame 1's depth
    write_rgbd_sequence(root, {"house": body}, occ, spec, progress=False)
    assert d1.read_bytes() == first and d0.stat().st_mtime_ns == stamp  # frame 1 again, the same; frame 0 kept
    write_rgbd_sequence(root, {"house": body}, occ, spec, depth_noise="none", progress=False)
    assert d1.read_bytes() != first  # another sensor model: every frame again
    spec3 = SequenceSpec(n_frames=3, seed=1, variants=("a_regular",), intrinsics=SMALL, photo_background=False)
    write_rgbd_sequence(root, {"house": body}, occ, spec3, depth_noise="none", progress=False)
    assert BopDataset(root).n_frames_of("obj_000001", "test/000011") == 3


@requires_render
def test_demo_with_depth_tracks_with_and_without_depth(tmp_path, capsys):
    """rbot demo --depth: an RGB-D sequence of the bundled drill, tracked with region + depth and with
    region alone on the same frames, both printed."""
    from rbot.cli import main

    assert main(["demo", "--depth", "--frames", "4", "--out", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert "drill, region + depth: success" in out and "drill, region alone: success" in out
    assert (tmp_path / "d" / "rgbd" / "rbot_scenes.json").is_file()
