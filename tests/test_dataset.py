import numpy as np
import pytest

from rbot import Intrinsics
from rbot.bench.dataset import RbotDataset, read_camera, read_frame, read_poses, write_camera, write_frame, write_poses
from rbot.bench.sequence import random_trajectory
from rbot.errors import DatasetError


def test_pose_round_trip_in_millimetres(tmp_path):
    P = random_trajectory(20, seed=0)
    write_poses(tmp_path / "p.txt", P)
    text = (tmp_path / "p.txt").read_text().splitlines()
    assert len(text) == 21 and len(text[1].split("\t")) == 12
    assert float(text[1].split("\t")[11]) == pytest.approx(P[0, 2, 3] * 1000, rel=1e-8)
    assert np.allclose(read_poses(tmp_path / "p.txt", 20), P, atol=1e-8)
    (tmp_path / "nohdr.txt").write_text("\n".join(text[1:]) + "\n")
    assert np.allclose(read_poses(tmp_path / "nohdr.txt"), P, atol=1e-8)


def test_bad_pose_files(tmp_path):
    P = random_trajectory(5, seed=0)
    write_poses(tmp_path / "p.txt", P)
    with pytest.raises(DatasetError, match="expected 7 pose rows, found 5"):
        read_poses(tmp_path / "p.txt", 7)
    lines = (tmp_path / "p.txt").read_text().splitlines()
    lines[3] = "1\t0\t0"
    (tmp_path / "short.txt").write_text("\n".join(lines))
    with pytest.raises(DatasetError, match=r"short.txt:4: expected 12 numbers"):
        read_poses(tmp_path / "short.txt")
    lines[3] = "a\tb\tc"
    (tmp_path / "bad.txt").write_text("\n".join(lines))
    with pytest.raises(DatasetError, match=r"bad.txt:4: malformed"):
        read_poses(tmp_path / "bad.txt")
    with pytest.raises(DatasetError, match="not found"):
        read_poses(tmp_path / "none.txt")


def test_camera_round_trip_and_rbot_file(tmp_path):
    cam = Intrinsics(650.048, 647.183, 323.828, 256.823, 640, 512)
    write_camera(tmp_path / "c.txt", cam)
    assert read_camera(tmp_path / "c.txt") == cam
    (tmp_path / "rbot.txt").write_text("fx\tfy\tcx\tcy\n650.048\t647.183\t324.328\t257.323\n")
    c = read_camera(tmp_path / "rbot.txt")
    assert (c.width, c.height) == (640, 512) and c.cx == pytest.approx(323.828)
    (tmp_path / "bad.txt").write_text("fx fy\n1 2\n")
    with pytest.raises(DatasetError, match="expected fx fy cx cy"):
        read_camera(tmp_path / "bad.txt")


def _tiny_dataset(root, n=4, size=(32, 24)):
    cam = Intrinsics(30.0, 30.0, 15.5, 11.5, *size)
    root.mkdir(parents=True, exist_ok=True)
    write_camera(root / "camera_calibration.txt", cam)
    write_poses(root / "poses_first.txt", random_trajectory(n, seed=1))
    (root / "obj" / "frames").mkdir(parents=True)
    (root / "obj" / "obj.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    rng = np.random.default_rng(0)
    for i in range(n):
        write_frame(root / "obj" / "frames" / f"a_regular{i:04d}.png",
                    rng.integers(0, 255, (size[1], size[0], 3), np.uint8))
    return cam


def test_dataset_frames(tmp_path):
    cam = _tiny_dataset(tmp_path / "d")
    ds = RbotDataset(tmp_path / "d")
    assert ds.objects == ["obj"] and ds.n_frames == 4 and ds.camera == cam
    f = ds.frame("obj", "a_regular", 2)
    assert f.shape == (24, 32, 3) and f.dtype == np.uint8
    with pytest.raises(DatasetError, match="missing frame .*b_dynamiclight0000.png"):
        ds.check_frames("obj", "b_dynamiclight")
    write_frame(tmp_path / "d" / "obj" / "frames" / "a_regular0001.png", np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(DatasetError, match="10x10 but the camera file says 32x24"):
        ds.frame("obj", "a_regular", 1)
    with pytest.raises(DatasetError, match="unknown variant"):
        ds.frame("obj", "e_other", 1)


def test_rgb_order_round_trip(tmp_path):
    img = np.zeros((4, 4, 3), np.uint8)
    img[..., 0] = 200  # red
    write_frame(tmp_path / "r.png", img)
    assert (read_frame(tmp_path / "r.png")[..., 0] == 200).all()
