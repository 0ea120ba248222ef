import json

import numpy as np
import pytest
from conftest import MESHES, requires_render

from rbot import Intrinsics
from rbot.bench.metrics import pose_errors
from rbot.cli import main
from rbot.errors import InputError
from rbot.io import read_camera_file, read_pose_file, write_camera_file, write_pose_file

CAM = Intrinsics(325.0, 323.6, 161.9, 128.4, 320, 256)


def test_camera_and_pose_files(tmp_path):
    write_camera_file(tmp_path / "cam.json", CAM)
    assert read_camera_file(tmp_path / "cam.json") == CAM
    (tmp_path / "cam.yaml").write_text("fx: 325.0\nfy: 323.6\ncx: 161.9\ncy: 128.4\nwidth: 320\nheight: 256\n")
    assert read_camera_file(tmp_path / "cam.yaml") == CAM
    (tmp_path / "bad.yaml").write_text("fx: 325.0\n")
    with pytest.raises(InputError, match="missing"):
        read_camera_file(tmp_path / "bad.yaml")
    T = np.eye(4)
    T[:3, 3] = [0.01, 0.02, 0.6]
    write_pose_file(tmp_path / "p.json", T)
    assert np.allclose(read_pose_file(tmp_path / "p.json"), T)
    (tmp_path / "p.txt").write_text("1 0 0 0 1 0 0 0 1 10 20 600\n")
    assert np.allclose(read_pose_file(tmp_path / "p.txt", "mm"), T)
    with pytest.raises(InputError, match="millimetres"):
        read_pose_file(tmp_path / "p.txt", "m")
    (tmp_path / "behind.txt").write_text("1 0 0 0 1 0 0 0 1 0 0 -1\n")
    with pytest.raises(InputError, match="behind the camera"):
        read_pose_file(tmp_path / "behind.txt")


@requires_render
def test_track_a_rendered_mp4(tmp_path):
    from rbot import Body
    from rbot.bench.render import Renderer
    from rbot.bench.sequence import MovingBackground, random_trajectory
    from rbot.overlay import VideoWriter

    body = Body.from_file(MESHES / "drill.obj", 1.0)
    poses = random_trajectory(12, seed=4, diameter=body.diameter, intrinsics=CAM)
    r = Renderer(CAM, [body])
    bg = MovingBackground(CAM, 12, seed=4)
    w = VideoWriter(tmp_path / "seq.mp4", CAM.width, CAM.height, fps=30)
    for i, T in enumerate(poses):
        w.write(r.render([T], background=bg.frame(i), masks=False).rgb)
    w.close()
    write_camera_file(tmp_path / "cam.json", CAM)
    write_pose_file(tmp_path / "init.json", poses[0])
    rc = main(["track", str(tmp_path / "seq.mp4"), "--mesh", str(MESHES / "drill.obj"), "--unit", "m",
               "--camera", str(tmp_path / "cam.json"), "--init-pose", str(tmp_path / "init.json"),
               "--out", str(tmp_path / "out"), "--overlay", str(tmp_path / "overlay.mp4"), "--show-confidence",
               "--n-divides", "3", "--quiet"])
    assert rc == 0
    rows = [json.loads(line) for line in (tmp_path / "out" / "poses.jsonl").read_text().splitlines()]
    assert len(rows) == 12 and all(set(r) >= {"frame", "T_camera_body", "confidence", "lost"} for r in rows)
    errs = [pose_errors(np.array(r["T_camera_body"]), T) for r, T in zip(rows, poses)]
    assert sum(e[0] < 0.05 and e[1] < 5 for e in errs) >= 10
    assert (tmp_path / "overlay.mp4").stat().st_size > 1000
    # --set: a TrackerConfig field on top of the defaults reaches the tracker (other poses, as good)
    rc = main(["track", str(tmp_path / "seq.mp4"), "--mesh", str(MESHES / "drill.obj"), "--camera",
               str(tmp_path / "cam.json"), "--init-pose", str(tmp_path / "init.json"), "--out", str(tmp_path / "set"),
               "--n-divides", "3", "--quiet", "--set", "lines.n_lines=150"])
    assert rc == 0
    other = [json.loads(line) for line in (tmp_path / "set" / "poses.jsonl").read_text().splitlines()]
    moved = [np.abs(np.array(a["T_camera_body"]) - np.array(b["T_camera_body"])).max()
             for a, b in zip(rows[1:], other[1:])]
    assert len(other) == 12 and max(moved) > 1e-6
    errs = [pose_errors(np.array(r["T_camera_body"]), T) for r, T in zip(other, poses)]
    assert sum(e[0] < 0.05 and e[1] < 5 for e in errs) >= 10


def test_track_errors(tmp_path, capsys):
    write_camera_file(tmp_path / "cam.json", CAM)
    rc = main(["track", str(tmp_path / "none.mp4"), "--mesh", str(MESHES / "drill.obj"), "--camera",
               str(tmp_path / "cam.json"), "--init-pose", str(tmp_path / "a.json"),
               "--init-pose", str(tmp_path / "b.json")])
    assert rc == 1 and "one pose per mesh" in capsys.readouterr().err
    for bad, says in (("no_such_field=1", "unknown parameter"),
                      ("optimizer.n_global_iterations=9", "n_global_iterations"),
                      ("n_lines=100", "named 'lines.n_lines'")):
        rc = main(["track", str(tmp_path / "none.mp4"), "--mesh", str(MESHES / "drill.obj"), "--camera",
                   str(tmp_path / "cam.json"), "--init-pose", str(tmp_path / "a.json"), "--set", bad,
                   "--out", str(tmp_path / "out")])
        assert rc == 1 and says in capsys.readouterr().err and not (tmp_path / "out").exists()


@requires_render
def test_track_two_bodies_from_an_image_folder(tmp_path):
    from rbot import Body
    from rbot.bench.dataset import write_frame
    from rbot.bench.render import Renderer
    from rbot.bench.sequence import MovingBackground, random_trajectory

    names = ["house", "lbracket"]
    bodies = [Body.from_file(MESHES / f"{n}.obj", 1.0) for n in names]
    trajs = [random_trajectory(6, seed=7 + k, diameter=0.5, intrinsics=CAM, border_fraction=0.0) for k in range(2)]
    trajs[0][:, 0, 3] -= 0.08
    trajs[1][:, 0, 3] += 0.08
    r = Renderer(CAM, bodies)
    bg = MovingBackground(CAM, 6, seed=7, photo=False)
    (tmp_path / "frames").mkdir()
    for i in range(6):
        write_frame(tmp_path / "frames" / f"{i:04d}.png", r.render([trajs[0][i], trajs[1][i]], background=bg.frame(i),
                                                                masks=False).rgb)
    write_camera_file(tmp_path / "cam.json", CAM)
    args = ["track", str(tmp_path / "frames"), "--unit", "m", "--camera", str(tmp_path / "cam.json"),
            "--out", str(tmp_path / "out"), "--n-divides", "3", "--quiet"]
    for k, n in enumerate(names):
        write_pose_file(tmp_path / f"{n}.json", trajs[k][0])
        args += ["--mesh", str(MESHES / f"{n}.obj"), "--init-pose", str(tmp_path / f"{n}.json")]
    assert main(args) == 0
    rows = [json.loads(line) for line in (tmp_path / "out" / "poses.jsonl").read_text().splitlines()]
    assert len(rows) == 12 and {r["body"] for r in rows} == set(names)
    for r in rows:
        T_gt = trajs[names.index(r["body"])][r["frame"]]
        et, er = pose_errors(np.array(r["T_camera_body"]), T_gt)
        assert et < 0.02 and er < 5.0


@requires_render
def test_track_from_a_box(tmp_path, capsys):
    """Rbot track --init-box X,Y,W,H on an image folder: the first pose is found in the box
    (the drill's box grown by 10 %), and the run tracks on; an empty box is a clear error."""
    from rbot import RBOT_INTRINSICS as RCAM
    from rbot import Body, TemplateConfig
    from rbot.bench.dataset import write_frame
    from rbot.bench.render import Renderer
    from rbot.bench.sequence import MovingBackground, random_trajectory
    from rbot.method import Projection
    from rbot.template_cache import cached_templates

    body = Body.from_file(MESHES / "drill.obj", 1.0)
    poses = random_trajectory(6, seed=2, diameter=body.diameter, intrinsics=RCAM)
    r, bg = Renderer(RCAM, [body]), MovingBackground(RCAM, 6, seed=2)
    (tmp_path / "frames").mkdir()
    for i, T in enumerate(poses):
        write_frame(tmp_path / "frames" / f"{i:03d}.png", r.render([T], background=bg.frame(i), masks=False).rgb)
    write_camera_file(tmp_path / "cam.json", RCAM)
    def true_box(T):  # the projected contour's box, grown by 10 %
        p = Projection(cached_templates(body, TemplateConfig(n_divides=3)), T, 200, RCAM)
        c = p.center[p.ok]
        x, y, w, h = c[:, 0].min(), c[:, 1].min(), np.ptp(c[:, 0]), np.ptp(c[:, 1])
        return [round(float(v), 1) for v in (x - 0.05 * w, y - 0.05 * h, 1.1 * w, 1.1 * h)]

    box = ",".join(str(v) for v in true_box(poses[0]))
    base = ["track", str(tmp_path / "frames"), "--mesh", str(MESHES / "drill.obj"), "--camera",
            str(tmp_path / "cam.json"), "--n-divides", "3", "--quiet"]
    assert main(base + ["--init-box", box, "--out", str(tmp_path / "out")]) == 0
    rows = [json.loads(line) for line in (tmp_path / "out" / "poses.jsonl").read_text().splitlines()]
    errs = [pose_errors(np.array(row["T_camera_body"]), T) for row, T in zip(rows, poses)]
    assert len(rows) == 6 and all(e[0] < 0.02 and e[1] < 5 for e in errs), errs
    # another system's output: a late pose for frame 1 arriving at frame 3, a box of frame 4, an empty box of 5
    dets = [{"frame": 1, "available_at": 3, "T_camera_body": poses[1].tolist()},
        {"frame": 4, "box": true_box(poses[4])}, {"frame": 5, "box": [5, 5, 90, 70]},
        {"frame": 2, "available_at": 5, "T_camera_body": poses[2].tolist()}]  # older than the restart at 4
    (tmp_path / "dets.jsonl").write_text("\n".join(json.dumps(d) for d in dets) + "\n")
    capsys.readouterr()
    assert main(base + ["--init-box", box, "--detections", str(tmp_path / "dets.jsonl"),
                        "--out", str(tmp_path / "d")]) == 0
    err = capsys.readouterr().err
    assert "frame 5: no body found in the box" in err  # reported; tracking went on
    assert "correction for frame 2 not applied: it is older than the restart at frame 4" in err
    rows = [json.loads(line) for line in (tmp_path / "d" / "poses.jsonl").read_text().splitlines()]
    errs = [pose_errors(np.array(row["T_camera_body"]), T) for row, T in zip(rows, poses)]
    assert len(rows) == 6 and all(e[0] < 0.02 and e[1] < 5 for e in errs), errs
    for bad, msg in (("{not json", "not JSON"), ('{"frame": 1}', "either"),
                     ('{"frame": -1, "box": [1, 2, 3, 4]}', "frame"),
                     ('{"frame": 2, "available_at": 1, "box": [1, 2, 30, 40]}', "available_at"),
                     ('{"frame": 1, "box": [1, 2]}', "x, y, w, h"), ('{"frame": 1, "T_camera_body": [[1]]}', "4x4")):
        (tmp_path / "bad.jsonl").write_text(bad + "\n")
        assert main(base + ["--init-box", box, "--detections", str(tmp_path / "bad.jsonl"),
                            "--out", str(tmp_path / "b")]) == 1
        assert msg in capsys.readouterr().err, bad
    assert main(base + ["--init-box", "5,5,90,70", "--out", str(tmp_path / "empty")]) == 1
    assert "no body found in --init-box" in capsys.readouterr().err
    assert not (tmp_path / "empty" / "poses.jsonl").exists()  # nothing half-written
    for extra, msg in ((["--init-box", "1,2,3"], "expected X,Y,W,H"),
                       (["--init-box", box, "--init-pose", "p.json"], "not both"),
                       (["--init-box", box, "--mesh", str(MESHES / "house.obj")], "one --mesh"),
                       ([], "--init-pose FILE"),
                       (["--init-box", box, "--init-distance", "-1"], "--init-distance")):
        assert main(base + extra + ["--out", str(tmp_path / "x")]) == 1
        assert msg in capsys.readouterr().err


def test_a_correction_applied_against_a_confident_track_is_said_on_stderr(capsys):
    """rbot track --detections: a late pose that disagreed with a confident track but was borne out
    by the image is applied and named on stderr; a refused one names the reason."""
    from rbot.cli.track import _apply_detection
    from rbot.corrections import CorrectionResult

    class Fake:
        def __init__(self, result):
            self.result = result

        def correct(self, T, k):
            return self.result

        def refine(self, frame, T):
            return ("refined", T)

    T = np.eye(4)
    ok = CorrectionResult(True, T, "", 0.052, 31.4, retracked=True, disagreed=True)
    out, restart = _apply_detection(Fake(ok), None, ("pose", 7, T), 17, ["old"], 0)
    assert out == [("refined", T)] and restart == 0
    assert ("frame 17: correction for frame 7 applied against a confident track (5.2 cm / 31.4 deg"
            in capsys.readouterr().err)
    no = CorrectionResult(False, T, "it disagrees with a confident track", 0.1, 2.0, disagreed=True)
    assert _apply_detection(Fake(no), None, ("pose", 7, T), 17, ["old"], 0) == (["old"], 0)
    assert "correction for frame 7 not applied: it disagrees" in capsys.readouterr().err
    plain = CorrectionResult(True, T, "", 0.001, 0.2)
    _apply_detection(Fake(plain), None, ("pose", 7, T), 17, ["old"], 0)
    assert capsys.readouterr().err == ""
