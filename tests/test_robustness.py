"""The bad-input catalogue of docs/robustness.md: one test per row (ids match the table)."""
import json

import numpy as np
import pytest
import trimesh
from conftest import MESHES

from rbot import Body, InputError, Intrinsics, MeshError, TemplateConfig, TemplateFileError, Templates, Tracker
from rbot.bench.dataset import RbotDataset, read_camera, read_poses, write_poses
from rbot.errors import DatasetError
from rbot.io import read_camera_file, read_pose_file

CAM = Intrinsics(160.0, 160.0, 79.5, 63.5, 160, 128)
GOOD = np.zeros((128, 160, 3), np.uint8)


@pytest.fixture(scope="module")
def house(templates_cache):
    return templates_cache("house", n_divides=1, n_points=60)


def pose(z=0.6, x=0.0):
    T = np.eye(4)
    T[:3, 3] = [x, 0.0, z]
    return T


def tracker(house):
    from rbot import TrackerConfig

    return Tracker(house[1], CAM, TrackerConfig(lines=dict(n_lines=60)))


FRAMES = {
    "F1 float frame": (np.zeros((128, 160, 3), np.float32), "uint8"),
    "F2 uint16 frame": (np.zeros((128, 160, 3), np.uint16), "uint8"),
    "F3 greyscale frame": (np.zeros((128, 160), np.uint8), "greyscale"),
    "F4 RGBA frame": (np.zeros((128, 160, 4), np.uint8), "RGBA"),
    "F5 wrong size": (np.zeros((120, 160, 3), np.uint8), "160x120 but the intrinsics are 160x128"),
    "F6 empty frame": (np.zeros((0, 0, 3), np.uint8), "0x0"),
    "F7 transposed frame": (np.zeros((160, 128, 3), np.uint8), "128x160"),
    "F8 list instead of array": ([[0, 0, 0]], "numpy array"),
    "F9 channel-first frame": (np.zeros((3, 128, 160), np.uint8), "shape"),
}


@pytest.mark.parametrize("case", list(FRAMES))
def test_frames(house, case):
    frame, match = FRAMES[case]
    with pytest.raises(InputError, match=match):
        tracker(house).track(frame, pose())


def test_F10_saturated_frame_is_a_result(house):
    r = tracker(house).track(np.full((128, 160, 3), 255, np.uint8), pose())
    assert np.all(np.isfinite(r.T_camera_body)) and 0 <= r.confidence <= 1


POSES = {
    "P1 NaN pose": (np.full((4, 4), np.nan), "NaN"),
    "P2 infinite translation": (np.array([[1, 0, 0, np.inf], [0, 1, 0, 0], [0, 0, 1, 1], [0, 0, 0, 1.0]]),
                                "NaN or infinite"),
    "P3 scaled rotation": (np.diag([2.0, 2.0, 2.0, 1.0]), "orthonormal"),
    "P4 reflection": (np.diag([1.0, 1.0, -1.0, 1.0]), "det -1"),
    "P5 3x4 matrix": (np.eye(4)[:3], "4x4"),
    "P6 integer matrix": (np.eye(4, dtype=int), "float"),
    "P7 bad bottom row": (np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1], [0, 0, 1, 1.0]]), "bottom row"),
}


@pytest.mark.parametrize("case", list(POSES))
def test_poses(house, case):
    T, match = POSES[case]
    with pytest.raises(InputError, match=match):
        tracker(house).track(GOOD, T)


@pytest.mark.parametrize("case, T", [("P8 behind the camera", pose(z=-0.5)),
                                     ("P9 far outside the image", pose(x=30.0)),
                                     ("P10 translation in millimetres", pose(z=600.0))])
def test_lost_poses_are_results(house, case, T):
    r = tracker(house).track(GOOD, T)
    assert r.lost and np.array_equal(r.T_camera_body, T)


def test_P11_pose_file_in_millimetres(tmp_path):
    (tmp_path / "p.txt").write_text("1 0 0 0 1 0 0 0 1 0 0 600\n")
    with pytest.raises(InputError, match="millimetres"):
        read_pose_file(tmp_path / "p.txt")


def test_M1_missing_mesh(tmp_path):
    with pytest.raises(MeshError, match="not found"):
        Body.from_file(tmp_path / "none.obj", 1.0)


def test_M2_empty_mesh(tmp_path):
    (tmp_path / "e.obj").write_text("")
    with pytest.raises(MeshError, match="no triangles"):
        Body.from_file(tmp_path / "e.obj", 1.0)


def test_M3_millimetres_passed_as_metres(tmp_path):
    trimesh.creation.box([120.0, 80.0, 40.0]).export(tmp_path / "mm.stl")  # a 12 cm part written in mm
    with pytest.raises(MeshError, match=r"unit_in_metres=0.001 \('mm'\)"):
        Body.from_file(tmp_path / "mm.stl", 1.0)


def test_M4_huge_mesh():
    with pytest.raises(MeshError, match="implausible"):
        Body.from_trimesh(trimesh.creation.box([50.0, 50.0, 50.0]), 1.0)


def test_M5_tiny_mesh():
    with pytest.raises(MeshError, match="implausible"):
        Body.from_trimesh(trimesh.creation.box([0.001, 0.001, 0.001]), 1.0)


def test_M6_only_degenerate_triangles():
    m = trimesh.Trimesh(np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0.0]]), np.array([[0, 1, 2]]), process=False)
    with pytest.raises(MeshError, match="degenerate"):
        Body.from_trimesh(m, 1.0).merged_mesh()


def test_M7_non_manifold_mesh_works():
    a = trimesh.creation.box([0.1, 0.1, 0.1])
    fin = trimesh.Trimesh(np.array([[0.05, 0.05, 0.05], [0.05, -0.05, 0.05], [0.12, 0.0, 0.05]]), [[0, 1, 2]])
    m = trimesh.util.concatenate([a, fin])  # an extra triangle hanging off an edge
    t = __import__("rbot").generate_templates(Body.from_trimesh(m, 1.0), TemplateConfig(n_divides=0, n_points=30))
    assert np.isfinite(t.centers).all()


def test_M8_nan_vertices():
    m = trimesh.creation.box([0.1, 0.1, 0.1])
    v = m.vertices.copy()
    v[2] = np.inf
    with pytest.raises(MeshError, match="non-finite"):
        Body.from_trimesh(trimesh.Trimesh(v, m.faces, process=False), 1.0)


def test_M9_unknown_unit():
    with pytest.raises(MeshError, match="unknown unit"):
        Body.from_file(MESHES / "drill.obj", "feet")


@pytest.fixture
def tfile(tmp_path, house):
    return house[1].save(tmp_path / "t.npz")


def test_T1_truncated_template_file(tmp_path, tfile):
    (tmp_path / "x.npz").write_bytes(tfile.read_bytes()[:1000])
    with pytest.raises(TemplateFileError, match="truncated"):
        Templates.load(tmp_path / "x.npz")


def test_T2_templates_of_another_mesh(tfile):
    with pytest.raises(TemplateFileError, match="another mesh"):
        Templates.load(tfile, body=Body.from_file(MESHES / "drill.obj", 1.0))


def test_T3_other_format_version(tmp_path, tfile):
    with np.load(tfile) as z:
        d = {k: z[k] for k in z.files}
    h = json.loads(str(d["header"]))
    h["version"] = 0
    d["header"] = np.array(json.dumps(h))
    np.savez(tmp_path / "v0.npz", **d)
    with pytest.raises(TemplateFileError, match="version 0"):
        Templates.load(tmp_path / "v0.npz")


def test_T4_edited_arrays(tmp_path, tfile):
    with np.load(tfile) as z:
        d = {k: z[k] for k in z.files}
    d["normals"][0, 0] = 0.0
    np.savez(tmp_path / "e.npz", **d)
    with pytest.raises(TemplateFileError, match="checksum"):
        Templates.load(tmp_path / "e.npz")


def test_T5_not_a_template_file(tmp_path):
    np.savez(tmp_path / "o.npz", a=np.zeros(3))
    with pytest.raises(TemplateFileError, match="not an rbot template file"):
        Templates.load(tmp_path / "o.npz")


def test_T6_other_generation_parameters(tfile):
    with pytest.raises(TemplateFileError, match="other parameters"):
        Templates.load(tfile, config=TemplateConfig(n_divides=1, n_points=61))


def test_C1_camera_file_missing_fields(tmp_path):
    (tmp_path / "c.json").write_text('{"fx": 100}')
    with pytest.raises(InputError, match="missing"):
        read_camera_file(tmp_path / "c.json")


def test_C2_camera_negative_focal(tmp_path):
    (tmp_path / "c.json").write_text('{"fx": -1, "fy": 1, "cx": 1, "cy": 1, "width": 10, "height": 10}')
    with pytest.raises(InputError, match="positive"):
        read_camera_file(tmp_path / "c.json")


def test_C3_camera_invalid_json(tmp_path):
    (tmp_path / "c.json").write_text('{"fx": ')
    with pytest.raises(InputError, match="invalid JSON"):
        read_camera_file(tmp_path / "c.json")


def test_D1_dataset_missing_root(tmp_path):
    with pytest.raises(DatasetError, match="not found"):
        RbotDataset(tmp_path / "nope")


def test_D2_malformed_pose_row(tmp_path):
    good = "\t".join(["1", "0", "0", "0", "1", "0", "0", "0", "1", "0", "0", "500"])
    (tmp_path / "p.txt").write_text("h\n" + good + "\n1\t2\tx\n")
    with pytest.raises(DatasetError, match=r"p.txt:3"):
        read_poses(tmp_path / "p.txt")


def test_D3_wrong_row_count(tmp_path):
    write_poses(tmp_path / "p.txt", np.tile(np.eye(4), (3, 1, 1)))
    with pytest.raises(DatasetError, match="expected 1001 pose rows, found 3"):
        read_poses(tmp_path / "p.txt", 1001)


def test_D4_camera_file_too_few_numbers(tmp_path):
    (tmp_path / "c.txt").write_text("fx fy\n1 2\n")
    with pytest.raises(DatasetError, match="expected fx fy cx cy"):
        read_camera(tmp_path / "c.txt")


def test_D5_non_rotation_in_pose_file(tmp_path):
    (tmp_path / "p.txt").write_text("\t".join(["2", "0", "0", "0", "1", "0", "0", "0", "1", "0", "0", "1"]) + "\n")
    with pytest.raises(DatasetError, match="not orthonormal"):
        read_poses(tmp_path / "p.txt")


def test_D6_missing_frames(tmp_path):
    from test_dataset import _tiny_dataset

    _tiny_dataset(tmp_path / "d", n=3)
    (tmp_path / "d" / "obj" / "frames" / "a_regular0001.png").unlink()
    with pytest.raises(DatasetError, match="missing frame"):
        RbotDataset(tmp_path / "d").check_frames("obj", "a_regular")
