import pytest

from rbot import __version__
from rbot.cli import main
from rbot.templates import Templates
from conftest import MESHES


def test_precompute(tmp_path, capsys):
    out = tmp_path / "t.npz"
    rc = main(["precompute", str(MESHES / "house.obj"), "--unit", "m", "-o", str(out), "--n-divides", "1",
               "--n-points", "50", "--quiet"])
    assert rc == 0
    line = capsys.readouterr().out
    assert "42 views x 50 points" in line and "MB" in line
    assert Templates.load(out).n_points == 50


def test_precompute_errors(tmp_path, capsys):
    assert main(["precompute", str(tmp_path / "nope.obj"), "--unit", "m", "-o", str(tmp_path / "x.npz")]) == 1
    assert "not found" in capsys.readouterr().err
    assert main(["precompute", str(MESHES / "house.obj"), "--unit", "mm", "-o", str(tmp_path / "x.npz")]) == 1
    assert "unit_in_metres=1" in capsys.readouterr().err


def test_version_and_help(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and __version__ in capsys.readouterr().out
    assert main([]) == 2
