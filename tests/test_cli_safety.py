"""Every command validates its arguments and paths before any work, answers with one clear line and
exit code 1, and never destroys a file. Ids match docs/robustness.md."""
import numpy as np
import pytest
from conftest import MESHES

from rbot import Intrinsics
from rbot.bench.dataset import write_camera, write_frame, write_poses
from rbot.cli import main

HOUSE = str(MESHES / "house.obj")


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    return rc, err


@pytest.fixture
def a_file(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("keep me")
    return f


def tiny_dataset(root, n=4, objects=True):
    cam = Intrinsics(30.0, 30.0, 15.5, 11.5, 32, 24)
    root.mkdir(parents=True, exist_ok=True)
    write_camera(root / "camera_calibration.txt", cam)
    T = np.eye(4)
    T[2, 3] = 0.6
    write_poses(root / "poses_first.txt", np.stack([T] * n))
    if objects:
        (root / "house" / "frames").mkdir(parents=True)
        import shutil

        shutil.copyfile(HOUSE, root / "house" / "house.obj")
        for i in range(n):
            write_frame(root / "house" / "frames" / f"a_regular{i:04d}.png", np.zeros((24, 32, 3), np.uint8))
    return root


# S1-S5: output paths onto a file, under a file
def test_S1_precompute_output_checks(tmp_path, a_file, capsys):
    rc, err = run(capsys, "precompute", HOUSE, "--unit", "m", "-o", tmp_path)
    assert rc == 1 and "existing folder" in err
    rc, err = run(capsys, "precompute", HOUSE, "--unit", "m", "-o", a_file / "t.npz")
    assert rc == 1 and "is a file, not a folder" in err
    rc, err = run(capsys, "precompute", HOUSE, "--unit", "m", "-o", HOUSE)
    assert rc == 1 and "also an input" in err
    other = tmp_path / "notes.npz"
    other.write_text("my notes")
    rc, err = run(capsys, "precompute", HOUSE, "--unit", "m", "-o", other, "--n-divides", "1", "--quiet")
    assert rc == 1 and "not an rbot template file" in err and other.read_text() == "my notes"
    assert a_file.read_text() == "keep me"


def test_S2_render_sequence_output_checks(tmp_path, a_file, capsys):
    rc, err = run(capsys, "render-sequence", a_file, "--frames", "3")
    assert rc == 1 and "existing file" in err and a_file.read_text() == "keep me"
    rc, err = run(capsys, "render-sequence", a_file / "seq", "--frames", "3")
    assert rc == 1 and "is a file, not a folder" in err


def test_S3_evaluate_output_checked_before_the_run(tmp_path, a_file, capsys):
    ds = tiny_dataset(tmp_path / "d")
    rc, err = run(capsys, "evaluate", ds, "--preset", "static", "--quiet", "--out", a_file)
    assert rc == 1 and "existing file" in err and a_file.read_text() == "keep me"
    assert not (ds / "results-static-step1").exists()


def test_S4_demo_output_checks(tmp_path, a_file, capsys):
    rc, err = run(capsys, "demo", "--out", a_file)
    assert rc == 1 and "existing file" in err
    for frames in ("1", "-5"):
        rc, err = run(capsys, "demo", "--frames", frames, "--out", tmp_path / "d")
        assert rc == 1 and "--frames must be >= 2" in err
    assert not (tmp_path / "d").exists()


def test_S5_track_output_checks(tmp_path, a_file, capsys):
    from rbot.io import write_camera_file, write_pose_file

    cam = Intrinsics(160.0, 160.0, 79.5, 63.5, 160, 128)
    write_camera_file(tmp_path / "cam.json", cam)
    T = np.eye(4)
    T[2, 3] = 0.6
    write_pose_file(tmp_path / "init.json", T)
    frames = tmp_path / "frames"
    frames.mkdir()
    write_frame(frames / "0.png", np.zeros((128, 160, 3), np.uint8))
    base = ["track", frames, "--mesh", HOUSE, "--camera", tmp_path / "cam.json", "--init-pose",
            tmp_path / "init.json", "--quiet", "--n-divides", "1"]
    rc, err = run(capsys, *base, "--out", a_file)
    assert rc == 1 and "existing file" in err
    rc, err = run(capsys, *base, "--out", a_file / "o")
    assert rc == 1 and "is a file, not a folder" in err
    rc, err = run(capsys, *base, "--out", frames)
    assert rc == 1 and "is also an input" in err and (frames / "0.png").is_file()
    rc, err = run(capsys, *base, "--out", tmp_path / "o", "--overlay", tmp_path / "cam.json")
    assert rc == 1 and "also an input" in err
    rc, err = run(capsys, *base, "--out", tmp_path / "o", "--overlay", tmp_path / "x.txt")
    assert rc == 1 and "video suffix" in err
    rc, err = run(capsys, *base, "--out", tmp_path / "o", "--max-frames", "0")
    assert rc == 1 and "--max-frames must be >= 1" in err
    rc, err = run(capsys, *base[:2], "--camera-index", "0", *base[2:], "--out", tmp_path / "o")
    assert rc == 1 and "not both" in err
    rc, err = run(capsys, "track", tmp_path / "nothing.mp4", *base[2:], "--out", tmp_path / "o")
    assert rc == 1 and "no such video" in err
    assert a_file.read_text() == "keep me" and not (tmp_path / "o").exists()


@pytest.mark.skipif(__import__("os").geteuid() == 0, reason="root ignores file permissions")
def test_S6_unwritable_output_folder(tmp_path, capsys):
    import os

    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o500)
    try:
        rc, err = run(capsys, "precompute", HOUSE, "--unit", "m", "-o", ro / "t.npz")
    finally:
        os.chmod(ro, 0o700)
    assert rc == 1 and "no write permission" in err


@pytest.mark.parametrize("flag, value, match", [
    ("--frame-step", "0", "frame step must be >= 1"), ("--frame-step", "-1", "frame step must be >= 1"),
    ("--frame-step", "100", "leaves no frame to score"), ("--max-frames", "0", "max frames must be >= 1"),
    ("--max-frames", "-3", "max frames must be >= 1"),
])
def test_S7_evaluate_frame_arguments(tmp_path, capsys, flag, value, match):
    ds = tiny_dataset(tmp_path / "d")
    rc, err = run(capsys, "evaluate", ds, "--preset", "static", "--quiet", flag, value)
    assert rc == 1 and match in err


def test_S8_evaluate_dataset_without_objects(tmp_path, capsys):
    ds = tiny_dataset(tmp_path / "d", objects=False)
    rc, err = run(capsys, "evaluate", ds, "--preset", "static", "--quiet")
    assert rc == 1 and "no objects" in err
    rc, err = run(capsys, "evaluate", tmp_path / "empty_or_missing", "--quiet")
    assert rc == 1 and "not found" in err
    (tmp_path / "plain").mkdir()
    rc, err = run(capsys, "evaluate", tmp_path / "plain", "--quiet")
    assert rc == 1 and "no dataset layout" in err


def test_S9_evaluate_unknown_objects_and_variants(tmp_path, capsys):
    ds = tiny_dataset(tmp_path / "d")
    rc, err = run(capsys, "evaluate", ds, "--preset", "static", "--quiet", "--objects", "cat")
    assert rc == 1 and "not in" in err
    rc, err = run(capsys, "evaluate", ds, "--preset", "static", "--quiet", "--variants", "e_fog")
    assert rc == 1 and "not available" in err


def test_S10_evaluate_mesh_unit_option(tmp_path, capsys):
    ds = tiny_dataset(tmp_path / "d")
    rc, err = run(capsys, "evaluate", ds, "--quiet", "--mesh-unit", "furlong", "--variants", "a_regular")
    assert rc == 1 and "unknown unit" in err


def test_S11_output_on_a_read_only_filesystem(capsys):
    """/proc refuses new files even to root: the command ends with one line, no traceback."""
    rc, err = run(capsys, "precompute", HOUSE, "--unit", "m", "-o", "/proc/rbot-test.npz", "--n-divides", "0",
                  "--n-points", "20", "--quiet")
    assert rc == 1 and "Traceback" not in err and "rbot precompute: error" in err


def test_S12_unusable_home_for_the_cache(tmp_path, monkeypatch, capsys):
    from rbot import Body
    from rbot.template_cache import cached_templates
    from rbot.templates import TemplateConfig

    (tmp_path / "home").write_text("a file, not a folder")
    monkeypatch.delenv("RBOT_CACHE", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    t = cached_templates(Body.from_file(HOUSE, 1.0), TemplateConfig(n_divides=0, n_points=20))
    assert t.n_views == 12 and "RBOT_CACHE" in capsys.readouterr().err


def test_S13_render_sequence_keeps_meshes_with_the_same_name_apart(tmp_path, capsys):
    from conftest import osmesa_available

    if not osmesa_available():
        pytest.skip("OSMesa is not installed")
    import shutil

    for d in ("a", "b"):
        (tmp_path / d).mkdir()
    shutil.copyfile(MESHES / "house.obj", tmp_path / "a" / "part.obj")
    shutil.copyfile(MESHES / "lbracket.obj", tmp_path / "b" / "part.obj")
    rc = main(["render-sequence", str(tmp_path / "seq"), "--mesh", str(tmp_path / "a" / "part.obj"), "--mesh",
               str(tmp_path / "b" / "part.obj"), "--frames", "2", "--variants", "a_regular", "--quiet",
               "--procedural-background"])
    assert rc == 0
    assert (tmp_path / "seq" / "part" / "part.obj").is_file() and (tmp_path / "seq" / "part_2" / "part_2.obj").is_file()


def test_S14_evaluate_set_and_track_defaults(tmp_path, capsys):
    from rbot.cli.evaluate import parse_settings

    assert parse_settings(["histograms.n_bins=16", "confidence.normalised=true", "lines.scales=[6,3,1]"]) == {
        "histograms.n_bins": 16, "confidence.normalised": True, "lines.scales": (6, 3, 1)}
    ds = tiny_dataset(tmp_path / "d")
    for bad, match in (("histograms.n_binz=16", "unknown parameter"), ("histograms.n_bins=abc", "not a number"),
                       ("histograms.n_bins=17", "n_bins"), ("n_bins=16", "named 'histograms.n_bins'"),
                       ("doubt_threshold=0.7", "measured, not adopted and removed")):
        rc, err = run(capsys, "evaluate", ds, "--quiet", "--set", bad)
        assert rc == 1 and match in err
    rc, err = run(capsys, "evaluate", ds, "--quiet", "--preset", "static", "--track-defaults")
    assert rc == 1 and "real tracker preset" in err


