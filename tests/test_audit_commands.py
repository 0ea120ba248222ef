"""The commands and the tracker's start / correct API refuse what they cannot use, in one
line naming the problem and the fix, and never rewrite an input. Ids: docs/robustness.md, section
"Commands and the tracker API"."""
import json
import math
import os
import shutil
import warnings

import numpy as np
import pytest
from conftest import MESHES, requires_render
from test_cli_safety import tiny_dataset

from rbot import Intrinsics, Tracker
from rbot.cli import main
from rbot.errors import InputError

HOUSE = MESHES / "house.obj"
CAM = Intrinsics(60.0, 60.0, 31.5, 23.5, 64, 48)


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.err


def pose(z=0.6, x=0.0):
    T = np.eye(4)
    T[:3, 3] = [x, 0.0, z]
    return T


@pytest.fixture(scope="module")
def tracker_and_frame(templates_cache):
    """A tracker of the house (42 views) reset on a grey frame of a small camera."""
    _, t = templates_cache("house", n_divides=1)
    frame = np.full((CAM.height, CAM.width, 3), 128, np.uint8)
    frame[16:32, 24:40] = (200, 40, 40)
    tr = Tracker(t, CAM)
    tr.reset(frame, pose())
    return tr, frame


# ------------------------------------------------------------------ 1: inputs where a command writes
def _part(where):
    where.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(HOUSE, where)
    return where.read_bytes()


def test_C1_render_sequence_refuses_an_input_mesh_where_it_writes_one(tmp_path, capsys):
    root = tmp_path / "root"
    mesh = root / "part" / "part.obj"
    before = _part(mesh)
    rc, err = run(capsys, "render-sequence", root, "--mesh", mesh, "--frames", "2", "--quiet")
    assert rc == 1 and str(mesh) in err and "copy" in err, err
    assert mesh.read_bytes() == before and not (root / "poses_first.txt").exists()


def test_C2_render_sequence_refuses_an_occluder_where_it_writes_the_occluder(tmp_path, capsys):
    root = tmp_path / "root"
    occ = root / "squirrel_small.obj"
    before = _part(occ)
    rc, err = run(capsys, "render-sequence", root, "--occluder", occ, "--frames", "2", "--quiet")
    assert rc == 1 and str(occ) in err, err
    assert occ.read_bytes() == before and not (root / "poses_first.txt").exists()


def test_C3_render_sequence_refuses_a_link_to_an_input_where_it_writes(tmp_path, capsys):
    mesh = tmp_path / "mine" / "part.obj"
    before = _part(mesh)
    for kind in ("symlink", "hardlink"):
        root = tmp_path / kind
        (root / "part").mkdir(parents=True)
        (os.symlink if kind == "symlink" else os.link)(mesh, root / "part" / "part.obj")
        rc, err = run(capsys, "render-sequence", root, "--mesh", mesh, "--frames", "2", "--quiet")
        assert rc == 1 and str(mesh) in err, (kind, err)
        assert mesh.read_bytes() == before


def test_C4_demo_refuses_an_input_mesh_where_it_writes_one(tmp_path, capsys):
    out = tmp_path / "d"
    mesh = out / "sequence" / "part" / "part.obj"
    before = _part(mesh)
    rc, err = run(capsys, "demo", "--mesh", mesh, "--out", out, "--frames", "2")
    assert rc == 1 and str(mesh) in err, err
    assert mesh.read_bytes() == before and not (out / "sequence" / "poses_first.txt").exists()


@requires_render
def test_C5_an_input_elsewhere_in_the_output_root_is_read_and_kept(tmp_path, capsys):
    root = tmp_path / "root"
    mesh = root / "meshes" / "part.obj"
    before = _part(mesh)
    rc, err = run(capsys, "render-sequence", root, "--mesh", mesh, "--frames", "2", "--variants", "a_regular",
                  "--procedural-background", "--quiet")
    assert rc == 0, err
    assert mesh.read_bytes() == before and (root / "part" / "part.obj").is_file()


@pytest.mark.parametrize("extra, says", [(["--seed", "-1"], "--seed must be >= 0"),
                                         (["--frames", str(10**12)], "at most 1,000,000"),
                                         (["--frames", "3", "--frame-step", str(10**12)], "at most 1,000,000")])
def test_C25_render_sequence_refuses_negative_seeds_and_endless_trajectories(tmp_path, capsys, extra, says):
    rc, err = run(capsys, "render-sequence", tmp_path / "r", "--mesh", HOUSE, "--quiet", *extra)
    assert rc == 1 and says in err, err
    assert not (tmp_path / "r").exists()
    rc, err = run(capsys, "demo", "--out", tmp_path / "d", "--frames", str(10**12))
    assert rc == 1 and "at most 1,000,000" in err, err


# ------------------------------------------------------------------ 6, 7: --symmetry
def test_C6_symmetry_order_is_bounded(tmp_path, capsys):
    from rbot.cli.evaluate import parse_symmetry

    with pytest.raises(InputError, match="360"):
        parse_symmetry(["drill=z:1000000000"])
    assert parse_symmetry(["drill=z:360"])["drill"][2] == 360
    ds = tiny_dataset(tmp_path / "d")
    for cmd in ("evaluate", "study"):
        rc, err = run(capsys, cmd, ds, "--variants", "a_regular", "--mesh-unit", "m", "--symmetry",
                      "house=z:1000000000", "--quiet", "--out", tmp_path / cmd)
        assert rc == 1 and "360" in err, err


def test_C7_symmetry_axis_is_normalised_and_must_pass_through_the_body(tmp_path, capsys):
    from rbot.bench.metrics import Scorer, unit_axis
    from rbot.cli.evaluate import parse_symmetry

    for tiny_or_huge in ("1e-200,1e-200,0", "1e300,1e300,0"):
        a = unit_axis(parse_symmetry([f"drill={tiny_or_huge}"])["drill"][0])
        assert np.allclose(a, [math.sqrt(0.5), math.sqrt(0.5), 0.0])
    with pytest.raises(InputError):
        parse_symmetry(["drill=0,0,0"])
    ds = tiny_dataset(tmp_path / "d")
    rc, err = run(capsys, "evaluate", ds, "--variants", "a_regular", "--mesh-unit", "m", "--preset", "static",
                  "--symmetry", "house=z@1e300,0,0", "--quiet", "--out", tmp_path / "o")
    assert rc == 1 and "house" in err and "misses the body" in err, err
    assert not (tmp_path / "o").exists()
    v = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], float)
    f = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
    with pytest.raises(InputError, match="misses the body"):
        Scorer(v, f, 0.2, (0, 0, 1), symmetry_point=(1e300, 0, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = Scorer(v, f, 0.2, (1e-200, 1e-200, 0))
        out = s.score(pose(), pose(), CAM)
    assert out["success_sym"] and out["rotation_error_sym_deg"] == 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        rc, err = run(capsys, "evaluate", ds, "--variants", "a_regular", "--mesh-unit", "m", "--preset", "static",
                      "--symmetry", "house=1e-200,1e-200,0", "--quiet", "--out", tmp_path / "o2")
    assert rc == 0, err


# ------------------------------------------------------------------ 9: one check for every pose entering the tracker
def test_C8_a_correction_in_millimetres_or_behind_the_camera_is_refused(tracker_and_frame):
    tr, _ = tracker_and_frame
    with pytest.raises(InputError, match="millimetres"):
        tr.correct(pose(600.0), 0)
    with pytest.raises(InputError, match="behind the camera"):
        tr.correct(pose(-0.6), 0)
    assert tr.correct(pose(0.6), 0).applied


def _track_args(tmp_path, *extra):
    from rbot.io import write_camera_file, write_pose_file

    write_camera_file(tmp_path / "cam.json", CAM)
    write_pose_file(tmp_path / "init.json", pose())
    (tmp_path / "frames").mkdir(exist_ok=True)
    return ["track", tmp_path / "frames", "--mesh", HOUSE, "--camera", tmp_path / "cam.json", "--init-pose",
            tmp_path / "init.json", "--out", tmp_path / "out", "--n-divides", "1", "--quiet", *extra]


def _detections(tmp_path, *lines):
    p = tmp_path / "dets.jsonl"
    p.write_text("\n".join(d if isinstance(d, str) else json.dumps(d) for d in lines) + "\n")
    return p


def test_C9_a_detection_in_millimetres_is_refused_as_init_pose_is(tmp_path, capsys):
    dets = _detections(tmp_path, {"frame": 1, "T_camera_body": pose(600.0).tolist()})
    rc, err = run(capsys, *_track_args(tmp_path, "--detections", dets))
    assert rc == 1 and "line 1" in err and "millimetres" in err, err
    dets = _detections(tmp_path, {"frame": 1, "T_camera_body": pose(-0.5).tolist()})
    rc, err = run(capsys, *_track_args(tmp_path, "--detections", dets))
    assert rc == 1 and "line 1" in err and "behind the camera" in err, err


# ------------------------------------------------------------------ 10: Tracker.initialize's arguments
@pytest.mark.parametrize("kw, says", [
    (dict(n_candidates="a"), "n_candidates"), (dict(n_candidates=-3), "n_candidates"),
    (dict(n_candidates=2.7), "n_candidates"), (dict(n_candidates=True), "n_candidates"),
    (dict(n_candidates=0), "n_candidates"),
    (dict(min_contrast="x"), "min_contrast"), (dict(min_contrast=float("nan")), "min_contrast"),
    (dict(min_contrast=-1.0), "min_contrast"),
    (dict(rotation=np.eye(4)), "3x3"), (dict(rotation=np.full((3, 3), np.nan)), "rotation"),
    (dict(rotation="abc"), "rotation"), (dict(rotation=np.eye(3) * 1j), "real numbers"),
    (dict(distance=10**400), "distance"), (dict(n_candidates=10**5000), "too long to show"),
])
def test_C10_initialize_refuses_bad_arguments(tracker_and_frame, kw, says):
    tr, frame = tracker_and_frame
    with pytest.raises(InputError, match=says):
        tr.initialize(frame, (20, 12, 24, 24), **kw)


def test_C11_initialize_box_and_distance(tracker_and_frame):
    from rbot.initialize import initialize

    tr, frame = tracker_and_frame
    with pytest.raises(InputError, match="string"):
        tr.initialize(frame, "1234")
    with pytest.raises(InputError, match="--init-distance"):  # cut on both axes: the size tells no depth
        tr.initialize(frame, (0, 0, CAM.width, CAM.height))
    r = initialize(tr, frame, (20, 12, 24, 24), distance=np.float32(0.6), n_candidates=np.int64(1))
    assert isinstance(r.found, bool)
    tr.reset(frame, pose())


# ------------------------------------------------------------------ 11: study run files
@pytest.mark.parametrize("content", ["[1, 2]", '"x"', "{}", "null", "NaN"])
def test_C12_study_run_files_of_the_wrong_shape_are_done_again(tmp_path, content):
    from rbot.bench.study import StudyRun, load_done

    run_ = StudyRun({}, "root", "rbot", [("o", "a_regular")], key="k" * 16)
    good = dict(key=run_.key, label="(base)", overrides={}, root="root", protocol="rbot", success=0.5,
                success_sym=0.5, losses=1, ms_median=3.0, sequences=[])
    (tmp_path / f"{run_.key}.json").write_text(json.dumps(good))
    assert load_done(tmp_path, run_) == good
    bad = [content] + [json.dumps({**good, k: v}) for k, v in (("ms_median", "3"), ("success", float("nan")),
                                                                ("success_sym", None), ("success", 2.0))]
    bad.append(json.dumps({k: v for k, v in good.items() if k != "ms_median"}))
    for text in bad:
        (tmp_path / f"{run_.key}.json").write_text(text)
        with pytest.warns(UserWarning, match="damaged"):
            assert load_done(tmp_path, run_) is None, text


def test_C13_study_columns_of_roots_with_the_same_folder_name_differ(tmp_path):
    from rbot.bench.study import StudyRun, write_outputs

    runs = [StudyRun({}, str(tmp_path / a / "data"), "rbot", [], key=a * 16) for a in "ab"]
    done = {r.key: dict(success=0.5, success_sym=0.5, ms_median=1.0) for r in runs}
    write_outputs(tmp_path, runs, done)
    head = (tmp_path / "study.md").read_text().splitlines()[0]
    assert "a/data, RBOT" in head and "b/data, RBOT" in head, head


def test_C14_study_refuses_a_field_in_both_grid_and_set(tmp_path, capsys):
    ds = tiny_dataset(tmp_path / "d")
    rc, err = run(capsys, "study", ds, "--grid", "histograms.n_bins=8,16", "--set", "histograms.n_bins=32",
                  "--quiet", "--out", tmp_path / "s")
    assert rc == 1 and "histograms.n_bins" in err and "--grid" in err and "--set" in err, err
    assert not (tmp_path / "s").exists()


# ------------------------------------------------------------------ 12, 16: evaluate's messages
def test_C15_a_scheduler_address_without_a_port_is_refused(tmp_path, capsys):
    from rbot.bench.parallel import check_execution

    for bad in ("garbage", "tcp://1.2.3.4", "tcp://host:99999", "tcp://host:x"):
        with pytest.raises(InputError, match="scheduler"):
            check_execution(1, bad)
    check_execution(1, "tcp://127.0.0.1:8786")
    ds = tiny_dataset(tmp_path / "d")
    rc, err = run(capsys, "evaluate", ds, "--preset", "static", "--quiet", "--scheduler", "garbage")
    assert rc == 1 and "garbage" in err and "host:port" in err, err


def test_C16_evaluate_names_its_own_unit_option(tmp_path, capsys):
    ds = tiny_dataset(tmp_path / "d")
    rc, err = run(capsys, "evaluate", ds, "--variants", "a_regular", "--preset", "static", "--quiet",
                  "--out", tmp_path / "o")
    assert rc == 1 and "--mesh-unit m" in err and "--unit m" not in err, err


# ------------------------------------------------------------------ Low: frames
@pytest.mark.parametrize("dtype, says", [(np.uint16, ">> 8"), (np.int8, "+ 128"),
                                         (bool, "frame.astype(np.uint8) * 255"), (np.float32, "np.clip")])
def test_C17_frame_dtype_messages_give_that_dtype_s_conversion(dtype, says):
    from rbot.tracker import check_frame

    with pytest.raises(InputError, match=r"uint8") as e:
        check_frame(np.zeros((CAM.height, CAM.width, 3), dtype), CAM)
    assert says in str(e.value), str(e.value)


def test_C18_a_non_contiguous_frame_is_made_contiguous_once(tracker_and_frame):
    from rbot.tracker import check_frame

    tr, frame = tracker_and_frame
    wide = np.zeros((CAM.height, 2 * CAM.width, 3), np.uint8)
    wide[:, ::2] = frame
    view = wide[:, ::2]
    assert not view.flags.c_contiguous
    got = check_frame(view, CAM)
    assert got.flags.c_contiguous and np.array_equal(got, frame)
    assert check_frame(frame, CAM) is frame  # a contiguous frame is not copied
    a = tr.track(frame, pose())
    tr.reset(frame, pose())
    b = tr.track(view, pose())
    tr.reset(frame, pose())
    assert np.array_equal(a.T_camera_body, b.T_camera_body) and a.confidence == b.confidence


# ------------------------------------------------------------------ Low: rbot track's boxes and detections
def test_C19_init_box_may_start_with_a_minus_sign(tmp_path, capsys):
    args = _track_args(tmp_path)
    i = args.index("--init-pose")
    args[i:i + 2] = ["--init-box", "-300,10,100,100"]
    args[1] = tmp_path / "none.mp4"
    rc, err = run(capsys, *args)
    assert rc == 1 and "no such video file" in err, err


@pytest.mark.parametrize("box, says", [([1, 2, 3, 4], "4 x 4"), ([1, 2, "a", 4], "number"),
                                       ([1000, 2, 30, 40], "outside"), ("1,2,30,40", "x, y, w, h")])
def test_C20_detection_boxes_are_checked_when_the_file_is_read(tmp_path, capsys, box, says):
    dets = _detections(tmp_path, {"frame": 0, "box": [10, 10, 20, 20]}, {"frame": 1, "box": box})
    rc, err = run(capsys, *_track_args(tmp_path, "--detections", dets))
    assert rc == 1 and "line 2" in err and says in err and "--init-box" not in err, err
    assert not (tmp_path / "out" / "poses.jsonl").exists()


@pytest.mark.parametrize("line, says", [('{"frame": 1' + "0" * 5000 + ', "box": [1, 2, 30, 40]}', "4,300 digits"),
                                        ("[" * 100000, "nested"), ('{"frame": 1, "frame": 2, "box": [1, 2, 30, 40]}',
                                                                   '"frame" is given twice')])
def test_C24_detections_lines_json_cannot_hold(tmp_path, capsys, line, says):
    rc, err = run(capsys, *_track_args(tmp_path, "--detections", _detections(tmp_path, line)))
    assert rc == 1 and "line 1" in err and says in err, err


def test_C21_detections_file_wording(tmp_path, capsys):
    rc, err = run(capsys, *_track_args(tmp_path, "--detections", tmp_path / "none.jsonl"))
    assert rc == 1 and "detections file not found" in err and "file file" not in err, err


def test_C22_detections_past_the_last_frame_are_named(tmp_path, capsys):
    from rbot.bench.dataset import write_frame

    args = _track_args(tmp_path)
    for i in range(2):
        write_frame(tmp_path / "frames" / f"{i}.png", np.full((CAM.height, CAM.width, 3), 90, np.uint8))
    dets = _detections(tmp_path, {"frame": 1, "T_camera_body": pose().tolist()},
                       {"frame": 1, "available_at": 7, "T_camera_body": pose().tolist()},
                       {"frame": 9, "box": [10, 10, 20, 20]})
    rc, err = run(capsys, *args, "--detections", dets)
    assert rc == 0, err
    assert "warning" in err and "frame 1 (arriving at 7)" in err and "frame 9" in err, err


def test_C26_a_detection_box_that_cannot_start_a_search_is_reported_not_fatal(tmp_path, capsys):
    from rbot.bench.dataset import write_frame

    args = _track_args(tmp_path)
    for i in range(2):
        write_frame(tmp_path / "frames" / f"{i}.png", np.full((CAM.height, CAM.width, 3), 90, np.uint8))
    dets = _detections(tmp_path, {"frame": 1, "box": [0, 0, CAM.width, CAM.height]})  # cut on both axes
    rc, err = run(capsys, *args, "--detections", dets)
    assert rc == 0 and "frame 1: the box" in err and "--init-distance" in err, err
    assert len((tmp_path / "out" / "poses.jsonl").read_text().splitlines()) == 2


# ------------------------------------------------------------------ Low: correct, reset
def test_C23_correct_and_reset_arguments(tracker_and_frame):
    tr, frame = tracker_and_frame
    with pytest.raises(InputError, match="negative"):
        tr.correct(pose(), -1)
    for force in ("yes", 1, None):
        with pytest.raises(InputError, match="force"):
            tr.correct(pose(), 0, force=force)
    assert tr.correct(pose(), 0, force=np.bool_(True)).applied
    with pytest.raises(InputError, match="behind the camera"):
        tr.reset(frame, pose(-0.6))
    with pytest.raises(InputError, match="millimetres"):
        tr.reset(frame, pose(600.0))
    assert tr.frame_index == 0  # the refused resets left the tracker as it was


def test_C27_set_and_grid_values_too_deep_or_too_long_are_refused(capsys):
    """--set / --grid values that JSON cannot hold (5000 digits, 100000 nested brackets): one line, exit 1."""
    from rbot.cli import main

    for argv in (["evaluate", "/nonexistent", "--set", "lines.scales=" + "[" * 100000],
                 ["study", "/nonexistent", "--grid", "lines.n_lines=" + "9" * 5000],
                 ["study", "/nonexistent", "--grid", "lines.scales=" + "[" * 100000]):
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert "error" in err and "Traceback" not in err
