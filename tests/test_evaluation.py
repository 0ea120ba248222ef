import json

import numpy as np
from test_dataset import _tiny_dataset

from rbot.bench.dataset import RbotDataset, write_poses
from rbot.bench.evaluate import evaluate
from rbot.bench.protocol import StaticTracker, run_sequence
from rbot.bench.report import markdown_table


class Scripted:
    """Returns the ground truth, except on `bad` frames where it returns a pose 10 cm off."""

    def __init__(self, gt, bad):
        self.gt, self.bad, self.calls, self.resets = gt, set(bad), 0, []
        self.frame_index = 0

    def reset(self, frame=None, T_camera_body=None):
        self.resets.append(None if T_camera_body is None else T_camera_body.copy())

    def track(self, frame, T):
        self.calls += 1
        i = self.calls  # frame index tracked (frames 1..N)
        out = self.gt[i].copy()
        if i in self.bad:
            out[0, 3] += 0.1
        return out


def test_protocol_counts_and_resets(tmp_path):
    _tiny_dataset(tmp_path / "d", n=11)
    ds = RbotDataset(tmp_path / "d")
    tr = Scripted(ds.poses_first, bad=[3, 4, 9])
    r = run_sequence(tr, ds, "obj", "a_regular")
    assert r.n_frames == 10 and r.success_5 == 0.7 and r.resets == 3
    # reset at start to pose 0, then to the ground truth of every failed frame
    assert len(tr.resets) == 4
    for k, i in enumerate([0, 3, 4, 9]):
        assert np.allclose(tr.resets[k], ds.poses_first[i])
    assert r.per_frame["success"] == [True, True, False, False, True, True, True, True, False, True]


def test_static_baseline_and_report(tmp_path):
    _tiny_dataset(tmp_path / "d", n=6)
    # a trajectory that moves 3 cm per frame: the static baseline fails every other frame
    P = np.tile(np.eye(4), (6, 1, 1))
    P[:, 2, 3] = 0.5 + 0.03 * np.arange(6)
    write_poses(tmp_path / "d" / "poses_first.txt", P)
    res = evaluate(lambda ds, o, v: StaticTracker(), tmp_path / "d", variants=["a_regular"],
                   out_dir=tmp_path / "out", progress=False, label="static")
    # frame 1: 3 cm ok; frame 2: 6 cm fail -> reset; frame 3 ok; frame 4 fail; frame 5 ok
    assert res[0].success_5 == 0.6 and res[0].resets == 2
    for f in ("report.md", "results.json", "results.csv", "per_frame.csv", "error_over_time.png",
              "success_per_frame.png", "success_per_variant.png"):
        assert (tmp_path / "out" / f).stat().st_size > 0
    data = json.loads((tmp_path / "out" / "results.json").read_text())
    assert data[0]["success_5"] == 0.6
    assert "| **mean** | 60.0 | **60.0** |" in markdown_table(res)
    assert "Losses and re-detections" not in (tmp_path / "out" / "report.md").read_text()  # resets: none


def test_a_report_without_resets_counts_losses_and_redetections(tmp_path):
    _tiny_dataset(tmp_path / "d", n=11)
    ds = RbotDataset(tmp_path / "d")
    evaluate(lambda ds_, o, v: Scripted(ds.poses_first, bad=[3, 4, 9, 10]), tmp_path / "d", variants=["a_regular"],
             out_dir=tmp_path / "out", progress=False, resets=False)
    text = (tmp_path / "out" / "report.md").read_text()
    # frames 3-4 lost and found at 5; 9-10 lost to the end of the run
    assert "## Losses and re-detections" in text and "| obj | 2 | 1 | 1 | 2 / 2 | 1 (2) |" in text


def test_frame_step(tmp_path):
    _tiny_dataset(tmp_path / "d", n=9)
    ds = RbotDataset(tmp_path / "d")
    r = run_sequence(StaticTracker(), ds, "obj", "a_regular", frame_step=2)
    assert r.per_frame["frame"] == [2, 4, 6, 8]
