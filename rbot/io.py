"""User-facing files: camera (JSON, YAML, ROS camera_info YAML, OpenCV FileStorage), initial poses
(JSON or text) and the atomic text writes of pose logs. Frame sources are rbot.frames."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .body import parse_unit
from .camera import Intrinsics
from .errors import InputError
from .geometry import check_entering_pose


def read_text(path, what: str = "text", error=InputError) -> str:
    """The text of a small numeric file: UTF-8 (with or without BOM), else Latin-1 (every byte is a
    character, so a comment in another encoding cannot stop a reader); binary files are refused."""
    path = Path(path)
    if not path.exists():
        raise error(f"{what} file not found: {path}")
    if not path.is_file():
        raise error(f"{what} path is not a file: {path}")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise error(f"cannot read {what} file {path}: {exc.strerror or exc}") from None
    if b"\x00" in data[:65536]:
        raise error(f"{path} is a binary file, not a {what} text file")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def _parse_json(path: Path, text: str):
    try:
        return json.loads(text, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: invalid JSON ({exc})") from None
    except RecursionError:
        raise InputError(f"{path}: JSON nested too deeply") from None
    except _RepeatedKey as exc:
        raise InputError(f"{path}: the key {exc.args[0]!r} is given twice; keep one") from None
    except ValueError as exc:  # an integer of more than sys.get_int_max_str_digits() digits
        raise InputError(f"{path}: a number has too many digits ({str(exc).split(';')[0]})") from None


class _RepeatedKey(Exception):
    pass


def _unique_keys(pairs) -> dict:
    """object_pairs_hook of json.loads: a dict, refusing a key given twice (json would keep the last)."""
    d = {}
    for k, v in pairs:
        if k in d:
            raise _RepeatedKey(k)
        d[k] = v
    return d


def _read_mapping(path: Path, text: str) -> dict:
    if path.suffix.lower() == ".json" or text.lstrip().startswith(("{", "[")):
        d = _parse_json(path, text)
        if not isinstance(d, dict):
            raise InputError(f"{path}: expected a JSON object {{...}}, got {type(d).__name__} {str(d)[:40]}")
        return d
    out = {}
    parent = None  # the key of a "key:" line with no value: indented "k: v" or "- v" lines below it fill it
    for lineno, line in enumerate(text.splitlines(), 1):  # YAML: "key: value", one level of nesting
        line = line.split("#", 1)[0].rstrip()
        indented = line[:1] in (" ", "\t")
        line = line.strip()
        if not line or line == "---":
            continue
        if indented and parent is not None and line.startswith("- "):
            if out[parent] is None:
                out[parent] = []
            if not isinstance(out[parent], list):
                raise InputError(f"{path}:{lineno}: a list item under {parent!r}, which holds 'key: value' lines")
            out[parent].append(_yaml_scalar(line[2:].strip()))
            continue
        if ":" not in line:
            raise InputError(f"{path}:{lineno}: expected 'key: value', got {line[:60]!r}")
        k, v = (x.strip() for x in line.split(":", 1))
        if indented and parent is not None:
            if out[parent] is None:
                out[parent] = {}
            if not isinstance(out[parent], dict):
                raise InputError(f"{path}:{lineno}: 'key: value' under {parent!r}, which holds a list")
            target = out[parent]
        else:
            target, parent = out, None
        if k in target:
            raise InputError(f"{path}:{lineno}: the key {k!r} is given twice; keep one")
        if target is out and (not v or v.startswith("!!")):  # "key:" or "key: !!opencv-matrix": a block follows
            parent, v = k, ""
        target[k] = _yaml_scalar(v)
    return out


def _yaml_scalar(v: str):
    """A YAML value as the flat reader takes it: None, a JSON list / object, a number (quoted numbers
    too: fx: '320' is 320), else the text."""
    if not v or v in ("~", "null"):
        return None
    if v[:1] in "[{":
        try:
            return json.loads(v)
        except ValueError:  # JSONDecodeError, or an integer of too many digits
            return v
    if len(v) >= 2 and v[0] == v[-1] and v[0] in "'\"":
        v = v[1:-1].strip()
    try:
        return float(v)
    except ValueError:
        return v


_K_KEYS = ("camera_matrix", "K", "cameraMatrix", "intrinsic_matrix", "cam_K")
_DIST_KEYS = ("distortion", "distortion_coefficients", "dist_coeffs", "distCoeffs", "D", "dist")
_SIZE_KEYS = (("width", "height"), ("image_width", "image_height"))


def _read_opencv_storage(path: Path, text: str) -> dict:
    """The nodes of an OpenCV FileStorage file (YAML or XML as cv2.FileStorage writes them)."""
    import cv2

    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
    except Exception as exc:  # cv2.error, or a SystemError from its bindings on garbage
        last = (str(exc).strip().splitlines() or [type(exc).__name__])[-1]
        raise InputError(f"{path}: not a readable OpenCV FileStorage file ({last})") from None
    try:
        return _storage_nodes(cv2, fs)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    except Exception as exc:
        raise InputError(f"{path}: not a readable OpenCV FileStorage file ({type(exc).__name__})") from None
    finally:
        fs.release()


def _storage_nodes(cv2, fs) -> dict:
    """Camera nodes of an open FileStorage: matrices as flat lists, numbers as floats."""
    if not fs.isOpened():
        raise InputError("not a readable OpenCV FileStorage file")
    out = {}
    for key in _K_KEYS + _DIST_KEYS + tuple(k for pair in _SIZE_KEYS for k in pair) + ("fx", "fy", "cx", "cy"):
        node = fs.getNode(key)
        if node.empty():
            continue
        if node.isSeq():
            items = [node.at(i) for i in range(node.size())]
            bad = next((n for n in items if not (n.isReal() or n.isInt())), None)
            if bad is not None:  # FileStorage reads a word as DBL_MAX: refuse it instead
                word = bad.string() if bad.isString() else "a nested value"
                raise InputError(f"{key}: {word!r} is not a number; {key} holds numbers only")
            out[key] = [n.real() for n in items]
        elif node.isReal() or node.isInt():
            out[key] = node.real()
        else:  # an !!opencv-matrix map, or something else
            m = node.mat()
            out[key] = None if m is None else m.reshape(-1).tolist()
    return out


_NAMED_DIST = ("k1", "k2", "p1", "p2", "k3")
#: ROS camera_info distortion models that are OpenCV's (k1 k2 p1 p2 k3 [k4 k5 k6]).
_ROS_MODELS = ("plumb_bob", "rational_polynomial")


def _check_camera_keys(path: Path, d: dict) -> None:
    """Refuse two keys for the same quantity (rbot would have to pick one), a ROS distortion model that is
    not OpenCV's, and numbers written as quoted text in JSON."""
    groups = [[k for k in _K_KEYS if k in d] + [k for k in ("fx", "fy", "cx", "cy") if k in d][:1],
              [k for k in _DIST_KEYS if k in d] + [k for k in _NAMED_DIST if k in d][:1],
              [a for a, b in _SIZE_KEYS if a in d or b in d]]
    for keys in groups:
        if len(keys) > 1:
            raise InputError(f"{path}: both {keys[0]!r} and {keys[1]!r} are given for the same camera "
                             "parameters; keep one of them")
    model = d.get("distortion_model")
    if model is not None and model not in _ROS_MODELS:
        raise InputError(f"{path}: distortion_model {model!r} is not OpenCV's pinhole distortion; rbot reads "
                         f"{' and '.join(_ROS_MODELS)} (k1 k2 p1 p2 k3 [k4 k5 k6]): undistort the frames "
                         "with that model first and pass a camera without distortion")
    for k in _K_KEYS + _DIST_KEYS + ("fx", "fy", "cx", "cy") + _NAMED_DIST + tuple(x for p in _SIZE_KEYS for x in p):
        vals = d.get(k)
        for v in (vals if isinstance(vals, list) else [vals]):
            if isinstance(v, str) and split_numbers(v) is not None and len(split_numbers(v)) == 1:
                raise InputError(f"{path}: {k} holds the text {v!r}, not a number; write the number without quotes")


def _matrix_data(path: Path, key: str, v):
    """A matrix as a flat list: a list as given, or the data of a {rows, cols, data} mapping (ROS
    camera_info YAML, OpenCV's !!opencv-matrix) whose size is checked."""
    if not isinstance(v, dict):
        return v
    data = v.get("data")
    if not isinstance(data, list):
        raise InputError(f"{path}: {key} needs 'data: [numbers]' (rows, cols, data), got {sorted(v)}")
    rows, cols = v.get("rows"), v.get("cols")
    if rows is not None or cols is not None:
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (rows, cols)) \
                or rows * cols != len(data):
            raise InputError(f"{path}: {key}: rows x cols = {rows} x {cols} but data holds {len(data)} numbers")
    return data


def read_camera_file(path) -> Intrinsics:
    """Camera file -> Intrinsics (pixel centres at integers, OpenCV axes).

    Accepted: JSON or flat YAML with fx, fy, cx, cy (or K / camera_matrix: 9 numbers row-major),
    width, height (or image_width, image_height) and optional distortion (OpenCV order k1 k2 p1
    p2 [k3 ...], as a list under distortion / dist_coeffs / D, or as keys k1 k2 p1 p2 k3); and
    OpenCV's own calibration files as cv2.FileStorage writes them (YAML with %YAML:1.0, or XML):
    camera_matrix, distortion_coefficients, image_width, image_height; and ROS camera_info YAML
    (camera_matrix / distortion_coefficients as {rows, cols, data}, distortion_model plumb_bob or
    rational_polynomial). Two keys for one quantity (K and fx, D and dist_coeffs, a key twice) are
    refused; quoted YAML numbers (fx: '320') are read as numbers."""
    path = Path(path)
    text = read_text(path, "camera")
    head = text.lstrip()[:200]
    if head.startswith("%YAML") or head.startswith("<?xml") or "<opencv_storage>" in head:
        d = _read_opencv_storage(path, text)
    else:
        d = _read_mapping(path, text)
    _check_camera_keys(path, d)
    kkey = next((k for k in _K_KEYS if k in d), None)
    try:
        if kkey is not None:
            K = np.asarray(_matrix_data(path, kkey, d[kkey]), dtype=np.float64).reshape(-1)
            if K.size != 9:
                raise InputError(f"{path}: {kkey} must hold 9 numbers (3x3 row-major), got {K.size}")
            fx, fy, cx, cy = K[0], K[4], K[2], K[5]
            if K[1] != 0 or K[3] != 0 or K[6] != 0 or K[7] != 0 or K[8] != 1:
                raise InputError(f"{path}: {kkey} must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], got {K.tolist()}")
        else:
            missing = [k for k in ("fx", "fy", "cx", "cy") if k not in d]
            if missing:
                raise InputError(f"{path}: missing {missing}; a camera file needs fx, fy, cx, cy (or K), width, height")
            fx, fy, cx, cy = (d[k] for k in ("fx", "fy", "cx", "cy"))  # Intrinsics checks each is a number
        size = next(((d[a], d[b]) for a, b in _SIZE_KEYS if a in d and b in d), None)
        if size is None:
            raise InputError(f"{path}: missing the image size; a camera file needs width and height "
                             "(or image_width and image_height)")
        w, h = size
        dkey = next((k for k in _DIST_KEYS if k in d), None)
        if dkey is not None:
            dist = _matrix_data(path, dkey, d[dkey])
            if dist is None:
                dist = ()
            if not isinstance(dist, (list, tuple)):
                raise InputError(f"{path}: {dkey} must be a list of OpenCV distortion coefficients, got {dist!r}")
            dist = list(dist)
        else:
            named = [k for k in _NAMED_DIST if k in d]
            dist = [d.get(k, 0.0) for k in _NAMED_DIST] if named else []
            if dist and "k3" not in d:
                dist = dist[:4]
        return Intrinsics(fx, fy, cx, cy, w, h, tuple(dist))
    except InputError as exc:
        msg = str(exc)
        raise InputError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"{path}: {exc}") from None


def write_camera_file(path, cam: Intrinsics) -> None:
    atomic_write_text(path, json.dumps(cam.to_dict(), indent=1) + "\n")


def _pose_numbers(path, vals) -> np.ndarray:
    """A pose given as nested lists / a flat list -> (4, 4) in file units; [R|t] 3x4 accepted."""
    try:
        arr = np.array(vals, dtype=np.float64)
    except (ValueError, TypeError):
        raise InputError(f"{path}: T_camera_body must be a 4x4 (or 3x4 [R|t]) matrix of numbers or 12/16 numbers; "
                         f"got a ragged or non-numeric value {str(vals)[:60]}") from None
    if arr.shape in ((4, 4), (16,)):
        return arr.reshape(4, 4).copy()
    if arr.shape == (3, 4):
        T = np.eye(4)
        T[:3] = arr
        return T
    if arr.shape == (12,):
        T = np.eye(4)
        T[:3, :3] = arr[:9].reshape(3, 3)
        T[:3, 3] = arr[9:]
        return T
    raise InputError(f"{path}: expected 12 numbers (r11..r33 tx ty tz), 16 (4x4 row-major), a 4x4 or a 3x4 [R|t] "
                     f"matrix, got shape {arr.shape}")


def read_pose_file(path, unit="m") -> np.ndarray:
    """4x4 T_camera_body (metres) from JSON {"T_camera_body": 4x4, 3x4, 12 or 16 numbers, "unit": "mm"}
    or a text file of 16 (4x4 row-major) or 12 (r11..r33 tx ty tz) numbers in `unit`, separated by
    spaces, tabs, commas or semicolons, with '#' comment lines allowed (as np.savetxt writes them).
    Rotations written with limited precision are projected to the nearest rotation (check_pose)."""
    path = Path(path)
    text = read_text(path, "pose")
    if path.suffix.lower() == ".json" or text.lstrip().startswith(("{", "[")):
        d = _parse_json(path, text)
        if isinstance(d, list):
            d = {"T_camera_body": d}
        if not isinstance(d, dict):
            raise InputError(f"{path}: a JSON pose file holds {{\"T_camera_body\": [[...], ...], \"unit\": \"m\"}}, "
                             f"got {type(d).__name__}")
        if "T_camera_body" not in d:
            raise InputError(f"{path}: JSON pose files need a 'T_camera_body' entry (found {sorted(d)[:5]})")
        T = _pose_numbers(path, d["T_camera_body"])
        if "unit" in d:
            unit = d["unit"]
            if isinstance(unit, bool) or not isinstance(unit, (str, int, float)):
                raise InputError(f"{path}: \"unit\" must be \"m\", \"mm\", \"cm\", \"in\" or a number of metres "
                                 f"per file unit, got {json.dumps(unit)[:40]}")
            try:
                parse_unit(unit)
            except InputError as exc:
                raise InputError(f"{path}: \"unit\": {exc}") from None
    else:
        lines = [line.split("#", 1)[0] for line in text.splitlines()]
        lines = [line for line in lines if line.strip()]
        while len(lines) > 1 and split_numbers(lines[0]) is None:
            lines = lines[1:]  # a header line of column names (r11 ... tz), as RBOT writes
        vals = []
        for line in lines:
            row = split_numbers(line)
            if row is None:
                bad = next(w for w in line.replace(",", " ").replace(";", " ").split() if split_numbers(w) is None)
                raise InputError(f"{path}: a text pose file holds 12 or 16 numbers; {bad[:30]!r} is not a number "
                                 "(comment lines start with #)")
            vals += row
        T = _pose_numbers(path, vals)
    scale = parse_unit(unit)
    T[:3, 3] *= scale
    return check_entering_pose(T, f"pose in {path}", "pass --pose-unit mm")


def split_numbers(line: str):
    """Floats of a line separated by whitespace, commas or semicolons; None if a word is not a number."""
    words = line.replace(",", " ").replace(";", " ").split()
    try:
        return [float(x) for x in words]
    except ValueError:
        return None


def write_pose_file(path, T: np.ndarray) -> None:
    atomic_write_text(path, json.dumps({"T_camera_body": np.asarray(T).tolist(), "unit": "m"}) + "\n")


def atomic_write_text(path, text: str) -> Path:
    """Write text to `path` through a temporary file in the same folder, renamed into place."""
    from .safefile import atomic_path

    with atomic_path(path) as tmp:
        Path(tmp).write_text(text)
    return Path(path)
