"""Issue 29, the file readers and writers: each test reproduces one input an adversarial pass found
(a raw exception, a silently wrong value or a silent choice) and checks rbot's answer now. Ids match the
section "Readers and writers" of docs/robustness.md."""
import json

import numpy as np
import pytest
import trimesh
from conftest import MESHES

from rbot import Body, InputError, Intrinsics, MeshError, TemplateConfig, load_or_generate
from rbot.bench.dataset import RbotDataset, read_frame, write_camera, write_frame, write_poses
from rbot.bench.layouts import detect_format
from rbot.errors import DatasetError
from rbot.geometry import exp_so3
from rbot.io import read_camera_file, read_pose_file

CAM_LINES = "fx: 320\nfy: 320\ncx: 159.5\ncy: 127.5\nwidth: 320\nheight: 256\n"
POSE16 = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0.5, 0, 0, 0, 1]


def _file(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def small_templates():
    from rbot.template_generation import generate_templates

    body = Body.from_file(MESHES / "house.obj", 1.0)
    return body, generate_templates(body, TemplateConfig(n_divides=0, n_points=10))


# ------------------------------------------------------------------------------------------------ camera files
@pytest.mark.parametrize("line", ["camera_matrix: [a, 0, 159.5, 0, 320, 127.5, 0, 0, 1]",
                                  "camera_matrix: [320, 0, 159.5, 0, 320, 127.5, 0, 0, 1]\n"
                                  "distortion_coefficients: [ a, b, c, d ]"])
def test_RW1_filestorage_words_are_not_dbl_max(tmp_path, line):
    p = _file(tmp_path, "c.yaml", f"%YAML:1.0\n---\n{line}\nimage_width: 320\nimage_height: 256\n")
    with pytest.raises(InputError, match=r"c\.yaml.*'a' is not a number"):
        read_camera_file(p)


def test_RW2_undistortion_maps_too_large_are_refused_up_front():
    from rbot.undistort import Undistorter

    cam = Intrinsics(80000.0, 80000.0, 49999.5, 39999.5, 100000, 80000, (0.1, 0, 0, 0))
    with pytest.raises(InputError, match="100000 x 80000.*undistort"):
        Undistorter(cam)


@pytest.mark.parametrize("kind", ["camera", "pose"])
def test_RW3_numbers_of_5000_digits(tmp_path, kind):
    big = "1" * 5000
    if kind == "camera":
        p = _file(tmp_path, "c.json", '{"fx": %s, "fy": 1, "cx": 1, "cy": 1, "width": 2, "height": 2}' % big)
        reader = read_camera_file
    else:
        p = _file(tmp_path, "p.json", '{"T_camera_body": [1,0,0,0,0,1,0,0,0,0,1,%s,0,0,0,1]}' % big)
        reader = read_pose_file
    with pytest.raises(InputError, match="digits"):
        reader(p)


@pytest.mark.parametrize("unit", [None, [1], True, {"m": 1}])
def test_RW4_pose_json_unit_of_the_wrong_type(tmp_path, unit):
    p = _file(tmp_path, "p.json", json.dumps({"T_camera_body": POSE16, "unit": unit}))
    with pytest.raises(InputError, match=r"p\.json.*unit"):
        read_pose_file(p)


@pytest.mark.parametrize("unit", [None, [0.001], True, b"mm"])
def test_RW5_body_unit_of_the_wrong_type(unit):
    with pytest.raises(MeshError, match="unit_in_metres must be"):
        Body.from_file(MESHES / "house.obj", unit)


def test_RW6_scaled_by_nan_and_template_seed_2_70():
    cam = Intrinsics(100.0, 100.0, 49.5, 49.5, 100, 100)
    for f in (float("nan"), float("inf"), 0.0, -1.0, "2", None, 1e-9):
        with pytest.raises(InputError, match="factor"):
            cam.scaled(f)
    assert cam.scaled(0.5).width == 50
    for kw in ({"seed": 2**70}, {"n_points": 2**70}, {"seed": 1e300}):
        with pytest.raises(InputError, match="must be an integer"):
            TemplateConfig(**kw)
    assert TemplateConfig(seed=2**63 - 1).seed == 2**63 - 1


@pytest.mark.parametrize("k", [(1e6, 0, 0, 0), (0, 0, 10, 0), (-1e6, 0, 0, 0)])
def test_RW7_absurd_distortion_is_refused(tmp_path, k):
    with pytest.raises(InputError, match="distortion.*outside the raw frame"):
        Intrinsics(320.0, 320.0, 159.5, 127.5, 320, 256, k)
    cam = Intrinsics(320.0, 320.0, 159.5, 127.5, 320, 256, (-0.3, 0.1, 0.001, 0.001, 0.0))  # a wide lens
    assert cam.has_distortion


@pytest.mark.parametrize("text, match", [
    ('{"K": [320,0,159.5,0,320,127.5,0,0,1], "fx": 300, "width": 320, "height": 256}', "K.*fx"),
    ('{"fx": 320, "fy": 320, "cx": 159.5, "cy": 127.5, "width": 320, "height": 256, "D": [0.1,0,0,0], '
     '"dist_coeffs": [0.2,0,0,0]}', "dist_coeffs.*'D'"),
    ('{"fx": 320, "fx": 300, "fy": 320, "cx": 159.5, "cy": 127.5, "width": 320, "height": 256}', "fx.*twice"),
    (CAM_LINES + "fx: 300\n", "fx.*twice"),
    (CAM_LINES + "distortion: [0.1, 0, 0, 0]\nk1: 0.2\n", "distortion.*k1"),
    (CAM_LINES + "image_width: 640\nimage_height: 512\n", "width.*image_width"),
])
def test_RW8_conflicting_camera_keys_are_refused(tmp_path, text, match):
    p = _file(tmp_path, "c.json" if text.startswith("{") else "c.yaml", text)
    with pytest.raises(InputError, match=match):
        read_camera_file(p)


@pytest.mark.parametrize("value", ["1e300", "1e7", "2.5", "inf"])
def test_RW9_image_size_out_of_range(tmp_path, value):
    p = _file(tmp_path, "c.yaml", "fx: 320\nfy: 320\ncx: 159.5\ncy: 127.5\n"
                                  f"image_width: {value}\nimage_height: 256\n")
    with pytest.raises(InputError, match="width"):
        read_camera_file(p)


ROS_YAML = """image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [500.5, 0, 319.5, 0, 501.25, 239.5, 0, 0, 1]
distortion_model: {model}
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.1, 0.02, 0.001, 0.002, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [500.5, 0, 319.5, 0, 0, 501.25, 239.5, 0, 0, 0, 1, 0]
"""


def test_RW10_ros_camera_info_yaml(tmp_path):
    cam = read_camera_file(_file(tmp_path, "ros.yaml", ROS_YAML.format(model="plumb_bob")))
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height) == (500.5, 501.25, 319.5, 239.5, 640, 480)
    assert cam.distortion == (-0.1, 0.02, 0.001, 0.002, 0.0)
    with pytest.raises(InputError, match="equidistant.*plumb_bob"):
        read_camera_file(_file(tmp_path, "fish.yaml", ROS_YAML.format(model="equidistant")))
    bad = ROS_YAML.format(model="plumb_bob").replace("cols: 5", "cols: 4")
    with pytest.raises(InputError, match="rows x cols"):
        read_camera_file(_file(tmp_path, "bad.yaml", bad))


def test_RW11_quoted_yaml_numbers(tmp_path):
    cam = read_camera_file(_file(tmp_path, "q.yaml", CAM_LINES.replace("fx: 320", "fx: '320'")
                                 .replace("height: 256", 'height: "256"')))
    assert cam.fx == 320.0 and cam.height == 256
    with pytest.raises(InputError, match="without quotes"):
        read_camera_file(_file(tmp_path, "q.json", '{"fx": "320", "fy": 320, "cx": 159.5, "cy": 127.5, '
                                                   '"width": 320, "height": 256}'))
    with pytest.raises(InputError, match="fx"):
        read_camera_file(_file(tmp_path, "w.yaml", CAM_LINES.replace("fx: 320", "fx: 'abc'")))


# ------------------------------------------------------------------------------------------------ BOP
def _bop(tmp_path, obj_id=1, gt_ids=("1", "2"), cam_ids=("1", "2"), objs=None):
    root = tmp_path / "bop"
    scene = root / "test" / "000001"
    (scene / "rgb").mkdir(parents=True, exist_ok=True)
    K = [600.0, 0.0, 159.5, 0.0, 600.0, 127.5, 0.0, 0.0, 1.0]
    cams = {k: {"cam_K": K} for k in cam_ids}
    ann = {"cam_R_m2c": list(np.eye(3).reshape(-1)), "cam_t_m2c": [0.0, 0.0, 700.0], "obj_id": obj_id}
    gts = {k: [dict(ann)] if objs is None else [dict(ann, obj_id=o) for o in objs[n]] for n, k in enumerate(gt_ids)}
    (scene / "scene_camera.json").write_text(json.dumps(cams))
    (scene / "scene_gt.json").write_text(json.dumps(gts))
    for k in gt_ids:
        write_frame(scene / "rgb" / f"{int(k):06d}.png", np.zeros((256, 320, 3), np.uint8))
    return root


@pytest.mark.parametrize("obj_id", ["x", None, [1], 1.7, True, "1", -1])
def test_RW12_bop_obj_id_not_an_integer(tmp_path, obj_id):
    from rbot.bench.bop import BopDataset

    with pytest.raises(DatasetError, match="obj_id"):
        BopDataset(_bop(tmp_path, obj_id))


def test_RW13_bop_zero_padded_ids_in_both_files(tmp_path):
    from rbot.bench.bop import BopDataset

    ds = BopDataset(_bop(tmp_path, gt_ids=("0001", "0002"), cam_ids=("0001", "0002")))
    assert ds.camera_of("obj_000001", "test/000001").fx == 600.0
    ds = BopDataset(_bop(tmp_path / "b", gt_ids=("1", "2"), cam_ids=("01", "002")))
    assert ds.camera_of("obj_000001", "test/000001").fx == 600.0
    with pytest.raises(DatasetError, match="'1' and '01'"):
        BopDataset(_bop(tmp_path / "c", gt_ids=("1", "01")))


def test_RW14_bop_skipped_sequences_say_why(tmp_path, capsys):
    from rbot.bench.bop import BopDataset

    with pytest.raises(DatasetError, match="obj_000002.*visible in 1 of 2 images"):
        BopDataset(_bop(tmp_path, objs=[[2], []]))
    ds = BopDataset(_bop(tmp_path / "b", objs=[[1, 2], [1]]))
    assert ds.objects == ["obj_000001"]
    assert "obj_000002" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------ BCOT
def _bcot(tmp_path, n_rows, frames):
    root = tmp_path / "bcot"
    seq = root / "s1" / "cat"
    seq.mkdir(parents=True)
    (root / "s1" / "K.txt").write_text("600 0 159.5\n0 600 127.5\n0 0 1\n")
    R = exp_so3(np.array([0.1, 0.2, 0.3]))
    row = "\t".join(f"{v:.9f}" for v in list(R.reshape(-1)) + [0, 0, 700]) + "\t"
    (seq / "pose.txt").write_text("\n".join([row] * n_rows) + "\n")
    for f in frames:
        write_frame(seq / f, np.zeros((256, 320, 3), np.uint8))
    return root


def test_RW15_bcot_pose_file_shorter_than_its_frames(tmp_path):
    from rbot.bench.bcot import BcotDataset

    ds = BcotDataset(_bcot(tmp_path, 3, [f"{i:04d}.png" for i in range(5)]))
    with pytest.raises(DatasetError, match="3 rows.*5 frames"):
        ds.poses_of("cat", "s1")


def test_RW16_bcot_two_files_for_one_frame(tmp_path):
    from rbot.bench.bcot import BcotDataset

    ds = BcotDataset(_bcot(tmp_path, 3, ["0000.png", "0001.png", "0002.png", "02.png"]))
    with pytest.raises(DatasetError, match="02.png.*0002.png|0002.png.*02.png"):
        ds.frame_path("cat", "s1", 2)


# ------------------------------------------------------------------------------------------------ RBOT
def _rbot(tmp_path, variants=("a_regular", "c_noisy"), n=2):
    root = tmp_path / "rbot"
    (root / "cat" / "frames").mkdir(parents=True)
    cam = Intrinsics(600.0, 600.0, 159.5, 127.5, 320, 256)
    R = exp_so3(np.array([0.1, 0.2, 0.3]))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, (0, 0, 0.7)
    write_poses(root / "poses_first.txt", np.array([T] * n))
    write_camera(root / "camera_calibration.txt", cam)
    trimesh.creation.box([100.0, 80.0, 60.0]).export(root / "cat" / "cat.obj")
    for v in variants:
        for i in range(n):
            write_frame(root / "cat" / "frames" / f"{v}{i:04d}.png", np.zeros((256, 320, 3), np.uint8))
    return root


def test_RW17_rbot_variants_are_the_ones_on_disk(tmp_path):
    from rbot.bench.protocol import sequences

    ds = RbotDataset(_rbot(tmp_path))
    assert ds.variants_of("cat") == ["a_regular", "c_noisy"]
    assert sequences(ds) == [("cat", "a_regular"), ("cat", "c_noisy")]
    with pytest.raises(InputError, match="b_dynamiclight.*not available"):
        sequences(ds, variants=["b_dynamiclight"])


def test_RW18_dataset_root_that_is_a_file(tmp_path):
    p = _file(tmp_path, "root.txt", "x")
    for fn in (detect_format, RbotDataset):
        with pytest.raises(DatasetError, match="is a file, not a folder"):
            fn(p)


def test_RW19_rerendering_fewer_frames_removes_the_old_ones(tmp_path, monkeypatch):
    import rbot.bench.render as render
    from rbot.bench.sequence import SequenceSpec, write_sequence

    class FakeRenderer:
        def __init__(self, cam, bodies):
            self.cam = cam

        def render(self, poses, lighting, background, masks=False):
            return type("R", (), {"rgb": background.copy()})()

        def close(self):
            pass

    monkeypatch.setattr(render, "Renderer", FakeRenderer)
    body = Body.from_file(MESHES / "house.obj", 1.0)
    cam = Intrinsics(100.0, 100.0, 39.5, 31.5, 80, 64)
    frames = tmp_path / "house" / "frames"
    marker = np.full((64, 80, 3), 7, np.uint8)

    def render(n):
        spec = SequenceSpec(n_frames=n, variants=("a_regular",), intrinsics=cam, photo_background=False)
        write_sequence(tmp_path, {"house": body}, body, spec, progress=False)

    render(5)
    (frames / "c_noisy0007.png").write_bytes(b"x")  # another variant: left alone
    write_frame(frames / "a_regular0000.png", marker)
    render(5)  # the same poses: an interrupted run resumes, the frames on disk are kept
    assert (read_frame(frames / "a_regular0000.png") == marker).all()
    render(3)  # other poses (the trajectory depends on the count): every frame is rendered again
    names = sorted(p.name for p in frames.iterdir())
    assert names == ["a_regular0000.png", "a_regular0001.png", "a_regular0002.png", "c_noisy0007.png"]
    assert not (read_frame(frames / "a_regular0000.png") == marker).all()


# ------------------------------------------------------------------------------------------------ meshes
def test_RW20_origin_far_from_a_small_mesh_is_named():
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    box.apply_translation((1.0, 0.0, 0.0))
    with pytest.raises(MeshError, match="origin is 1 m from its geometry.*T_body_mesh"):
        Body.from_trimesh(box, 1.0)
    T = np.eye(4)
    T[0, 3] = -1.0
    assert Body.from_trimesh(box, 1.0, T_body_mesh=T).diameter < 0.2


def test_RW21_random_bytes_stl_is_named_unreadable(tmp_path):
    p = tmp_path / "r.stl"
    p.write_bytes(np.random.default_rng(0).bytes(2000))
    with pytest.raises(MeshError, match=r"r\.stl.*not a readable STL") as exc:
        Body.from_file(p, 1.0)
    assert "charset" not in str(exc.value)


# ------------------------------------------------------------------------------------------------ writers
def test_RW22_templates_save_onto_a_folder_under_a_file_into_proc(tmp_path, small_templates):
    _, t = small_templates
    (tmp_path / "folder").mkdir()
    (tmp_path / "afile").write_text("x")
    cases = [(tmp_path / "folder", "is an existing folder"), (tmp_path / "afile" / "t.npz", "is a file, not a folder"),
             ("/proc/t.npz", "/proc/t.npz")]
    for path, match in cases:
        with pytest.raises(InputError, match=match) as exc:
            t.save(path)
        assert "/." not in str(exc.value) and not str(exc.value).endswith("/x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "folder"]
    assert not any((tmp_path / "folder").iterdir())


def test_RW23_a_cache_under_a_file_is_refused_before_generating(tmp_path, small_templates, monkeypatch):
    import rbot.template_generation as tg

    body, _ = small_templates
    (tmp_path / "afile").write_text("x")
    monkeypatch.setattr(tg, "generate_templates", lambda *a, **k: pytest.fail("generated before the path check"))
    with pytest.raises(InputError, match="afile.*is a file, not a folder"):
        load_or_generate(body, TemplateConfig(n_divides=0, n_points=10), tmp_path / "afile" / "c.npz")
    from rbot import Tracker

    with pytest.raises(InputError, match="afile.*is a file, not a folder"):
        Tracker.from_mesh(MESHES / "house.obj", Intrinsics(100.0, 100.0, 49.5, 49.5, 100, 100), unit_in_metres=1.0,
                          cache=str(tmp_path / "afile" / "c.npz"))


def test_RW24_output_messages_name_the_users_path(tmp_path):
    from rbot.safefile import check_output_dir

    (tmp_path / "afile").write_text("x")
    with pytest.raises(InputError) as exc:
        check_output_dir(tmp_path / "afile" / "sub")
    assert str(exc.value).startswith(f"output folder {tmp_path / 'afile' / 'sub'} cannot be created")
    assert "/x" not in str(exc.value)
