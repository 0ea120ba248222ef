"""rbot study: a grid of TrackerConfig values x datasets, resumable."""
import json

import pytest
from test_parallel import TCFG

from rbot.bench.study import grid, run_study
from rbot.cli import main
from rbot.cli.evaluate import TrackerFactory
from rbot.cli.study import parse_grid
from rbot.errors import InputError


class Counting:
    """make_factory that counts the configurations it builds trackers for and can refuse one."""

    def __init__(self, refuse=None):
        self.calls, self.refuse = [], refuse

    def __call__(self, overrides):
        self.calls.append(dict(overrides))
        if self.refuse is not None and overrides.get("confidence.lost_threshold") == self.refuse:
            return _Refusing("srt3d", template_config=TCFG, **overrides)
        return TrackerFactory("srt3d", template_config=TCFG, **overrides)


class _Refusing(TrackerFactory):
    def __call__(self, ds, obj, variant):
        raise InputError("refused on purpose")


def test_grid_and_parse_grid():
    assert grid({}) == [{}]
    assert grid({"a": [1, 2], "b": [True]}) == [{"a": 1, "b": True}, {"a": 2, "b": True}]
    assert parse_grid(["histograms.n_bins=16,32", "recovery.enabled=true,false"]) == {
        "histograms.n_bins": [16, 32], "recovery.enabled": [True, False]}
    assert parse_grid(["lines.scales=[[5,2,2,1],[6,4,2,1]]"]) == {"lines.scales": [(5, 2, 2, 1), (6, 4, 2, 1)]}
    for bad in (["n_bins"], ["=1"], ["n_bins="], ["n_bins=a,b"], ["n_bins=16", "n_bins=32"], ["scales=[]"]):
        with pytest.raises(InputError):
            parse_grid(bad)
    with pytest.raises(InputError):
        grid({"n_bins": []})


def test_study_runs_every_combination_and_resumes(four_runs, tmp_path):  # noqa: F811
    out = tmp_path / "study"
    kw = dict(variants=["a_regular"], max_frames=4, progress=False)
    f1 = Counting()
    done = run_study(out, [four_runs], {"confidence.lost_threshold": [0.4, 0.5]}, f1,
                     protocols=["rbot", "no-resets"], **kw)
    assert len(done) == 4 and len(f1.calls) == 4
    table = (out / "study.md").read_text()
    assert ("confidence.lost_threshold=0.4" in table and "confidence.lost_threshold=0.5" in table
            and "no resets" in table)
    for name in ("study.csv", "study.png"):
        assert (out / name).stat().st_size > 0
    # started again with one more value: only the new configuration runs
    f2 = Counting()
    done = run_study(out, [four_runs], {"confidence.lost_threshold": [0.4, 0.5, 0.6]}, f2,
                     protocols=["rbot", "no-resets"], **kw)
    assert len(done) == 6 and [c["confidence.lost_threshold"] for c in f2.calls] == [0.6, 0.6]
    # a damaged run file is done again, with a warning
    victim = sorted((out / "runs").glob("*.json"))[0]
    victim.write_text("{not json")
    f3 = Counting()
    with pytest.warns(UserWarning, match="damaged"):
        run_study(out, [four_runs], {"confidence.lost_threshold": [0.4, 0.5, 0.6]}, f3,
                  protocols=["rbot", "no-resets"], **kw)
    assert len(f3.calls) == 1 and json.loads(victim.read_text())["key"] == victim.stem


def test_a_failing_run_keeps_the_finished_ones(four_runs, tmp_path):  # noqa: F811
    out = tmp_path / "study"
    kw = dict(variants=["a_regular"], max_frames=3, progress=False)
    with pytest.raises(InputError, match="refused on purpose"):
        run_study(out, [four_runs], {"confidence.lost_threshold": [0.4, 0.45]}, Counting(refuse=0.45), **kw)
    assert len(list((out / "runs").glob("*.json"))) == 1  # 0.4 finished before 0.45 failed
    again = Counting()
    run_study(out, [four_runs], {"confidence.lost_threshold": [0.4, 0.45]}, again, **kw)
    assert [c["confidence.lost_threshold"] for c in again.calls] == [0.45]


def test_cli_study(four_runs, tmp_path, capsys):  # noqa: F811
    out = tmp_path / "s"
    assert main(["study", str(four_runs), "--grid", "histograms.n_bins=8,16", "--variants", "a_regular",
                 "--objects", "house", "--max-frames", "3", "--out", str(out), "--quiet", "--workers", "2"]) == 0
    text = capsys.readouterr().out
    assert "histograms.n_bins=8" in text and "histograms.n_bins=16" in text and "2 runs" in text
    # refused before any work: unknown field, bad value, bad protocol, bad workers
    for args, msg in ((["--grid", "n_binz=8"], "unknown parameter"), (["--grid", "n_bins=8"], "histograms.n_bins"),
                      (["--grid", "histograms.n_bins=8,17"], "n_bins must be a power of two"),
                      (["--grid", "histograms.n_bins=8", "--workers", "0"], "workers must be an integer")):
        assert main(["study", str(four_runs), *args, "--out", str(tmp_path / "x"), "--quiet"]) == 1
        assert msg in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
