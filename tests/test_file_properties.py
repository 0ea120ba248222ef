"""Property-based tests of rbot's file readers: pose files, camera files, dataset pose/camera files and
template files, generated or corrupted by random bytes. Whatever comes in, the reader returns a correct
result or raises an rbot error (RbotError subclasses), nothing else."""
import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from conftest import MESHES
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rbot import Intrinsics, RbotError, TemplateConfig, Templates
from rbot.bench.dataset import read_camera, read_poses
from rbot.geometry import check_pose, exp_so3
from rbot.io import read_camera_file, read_pose_file

SETTINGS = dict(derandomize=True, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                    st.sampled_from([0.0, 1.0, -1.0, 0.5, 600.0]))
number_text = st.one_of(numbers.map(str), st.sampled_from(["nan", "inf", "-", "1e309", "0x10", "", "1,5", "ä"]))
json_values = st.recursive(st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=5)),
                           lambda c: st.one_of(st.lists(c, max_size=5), st.dictionaries(st.text(max_size=5), c,
                                                                                        max_size=4)), max_leaves=20)


def write(data: bytes, suffix: str) -> Path:
    d = Path(tempfile.mkdtemp())
    p = d / f"f{suffix}"
    p.write_bytes(data)
    return p


def _rotation_text(seed, digits, sep):
    R = exp_so3(np.random.default_rng(seed).normal(size=3) * 2)
    return sep.join(f"{v:.{digits}f}" for v in list(R.reshape(-1)) + [10.0, -5.0, 600.0]), R


@settings(max_examples=150, **SETTINGS)
@given(st.one_of(st.binary(max_size=300),
                 st.lists(number_text, max_size=20).map(lambda w: " ".join(w).encode()),
                 json_values.map(lambda v: json.dumps({"T_camera_body": v, "unit": "mm"}).encode()),
                 json_values.map(lambda v: json.dumps(v).encode())),
       st.sampled_from([".txt", ".json"]))
def test_pose_files_give_a_pose_or_an_rbot_error(data, suffix):
    try:
        T = read_pose_file(write(data, suffix), "mm")
    except RbotError:
        return
    assert np.array_equal(check_pose(T), T) and 0 < T[2, 3] <= 50


@settings(max_examples=60, **SETTINGS)
@given(st.integers(0, 2**31 - 1), st.integers(5, 9), st.sampled_from([" ", "\t", ",", ";\t"]),
       st.sampled_from(["", "# header\n", "r11 r12 r13 r21 r22 r23 r31 r32 r33 tx ty tz\n"]))
def test_rounded_pose_text_is_read_as_the_nearest_rotation(seed, digits, sep, header):
    text, R = _rotation_text(seed, digits, sep)
    T = read_pose_file(write((header + text + "\n").encode(), ".txt"), "mm")
    assert np.abs(T[:3, :3] - R).max() < 2 * 10.0 ** -digits + 1e-12
    assert np.abs(T[:3, :3].T @ T[:3, :3] - np.eye(3)).max() < 1e-12


camera_dicts = st.dictionaries(st.sampled_from(["fx", "fy", "cx", "cy", "width", "height", "K", "distortion", "k1",
                                                "image_width", "image_height", "dist_coeffs"]), json_values,
                               max_size=8)


@settings(max_examples=150, **SETTINGS)
@given(st.one_of(st.binary(max_size=300), camera_dicts.map(lambda d: json.dumps(d).encode()),
                 camera_dicts.map(lambda d: "\n".join(f"{k}: {json.dumps(v)}" for k, v in d.items()).encode()),
                 st.binary(max_size=80).map(lambda b: b"%YAML:1.0\n---\n" + b)),
       st.sampled_from([".json", ".yaml", ".yml"]))
def test_camera_files_give_intrinsics_or_an_rbot_error(data, suffix):
    try:
        cam = read_camera_file(write(data, suffix))
    except RbotError:
        return
    assert isinstance(cam, Intrinsics) and cam.fx > 0 and cam.width >= 1


@settings(max_examples=150, **SETTINGS)
@given(st.one_of(st.binary(max_size=400),
                 st.lists(st.lists(number_text, max_size=14).map("\t".join), max_size=6).map(
                     lambda rows: ("\n".join(rows) + "\n").encode())))
def test_dataset_pose_and_camera_files(data):
    p = write(data, ".txt")
    for reader in (read_poses, read_camera):
        try:
            out = reader(p)
        except RbotError:
            continue
        if reader is read_poses:
            assert out.ndim == 3 and np.all(np.isfinite(out)) and (out[:, 2, 3] > 0).all()
        else:
            assert isinstance(out, Intrinsics)


@pytest.fixture(scope="module")
def template_bytes(tmp_path_factory):
    from rbot import Body
    from rbot.template_generation import generate_templates

    body = Body.from_file(MESHES / "house.obj", 1.0)
    t = generate_templates(body, TemplateConfig(n_divides=0, n_points=20))
    return body, t.save(tmp_path_factory.mktemp("tp") / "t.npz").read_bytes()


@settings(max_examples=150, **SETTINGS)
@given(st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=8),
       st.sampled_from(["overwrite", "truncate", "insert"]))
def test_corrupted_template_files(template_bytes, edits, how):
    body, data = template_bytes
    b = bytearray(data)
    for where, value in edits:
        k = int(where * len(b))
        if how == "overwrite":
            b[k] = value
        elif how == "truncate":
            b = b[:k]
            break
        else:
            b[k:k] = bytes([value])
    try:
        t = Templates.load(write(bytes(b), ".npz"), body=body)
    except RbotError:
        return
    assert t.mesh_hash == body.mesh_hash and np.isfinite(t.centers).all()
