import pytest
from conftest import MESHES

from rbot import __version__
from rbot.cli import main
from rbot.templates import Templates


def test_precompute(tmp_path, capsys):
    out = tmp_path / "t.npz"
    rc = main(["precompute", str(MESHES / "house.obj"), "--unit", "m", "-o", str(out), "--n-divides", "1",
               "--n-points", "50", "--quiet"])
    assert rc == 0
    line = capsys.readouterr().out
    assert "42 views x 50 points" in line and "MB" in line
    assert Templates.load(out).n_points == 50
    assert "silhouette twins: not checked" in line and "these have 50" in line  # too few points to judge


@pytest.mark.parametrize("name, says", [("house", "silhouette twins: 180 deg about the body z axis"),
                                        ("mug", "silhouette twins: 180 deg about the body x axis"),
                                        ("lbracket", "silhouette twins: none")])
def test_precompute_tells_the_silhouette_twins(tmp_path, capsys, name, says):
    """The house turned half a turn about its vertical axis, the mug upside down: the same outline."""
    assert main(["precompute", str(MESHES / f"{name}.obj"), "--unit", "m", "-o", str(tmp_path / "t.npz"),
                 "--n-divides", "2", "--n-points", "100", "--quiet"]) == 0
    assert says in capsys.readouterr().out


def test_describe_turn_names_every_candidate_turn():
    from rbot.twins import candidate_turns, describe_turn

    names = [describe_turn(S) for S in candidate_turns()]
    assert names[:5] == [f"{d} deg about the body x axis" for d in (90, 120, 180, 240, 270)]
    assert names[-1] == "270 deg about the body z axis" and len(set(names)) == 15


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


def test_evaluate_and_render_sequence_cli(tmp_path, capsys):
    from conftest import osmesa_available

    if not osmesa_available():
        pytest.skip("OSMesa missing")
    root = tmp_path / "seq"
    assert main(["render-sequence", str(root), "--mesh", str(MESHES / "house.obj"), "--frames", "4",
                 "--variants", "a_regular", "d_occlusion", "--procedural-background", "--quiet"]) == 0
    assert "1 objects x 2 variants x 4 frames" in capsys.readouterr().out
    assert main(["evaluate", str(root), "--preset", "static", "--variants", "a_regular", "--quiet",
                 "--out", str(tmp_path / "rep")]) == 0
    assert (tmp_path / "rep" / "report.md").exists()
    assert main(["evaluate", str(root), "--variants", "a_regular", "d_occlusion_modeled", "--strips", "--quiet",
                 "--out", str(tmp_path / "rep2")]) == 0
    assert (tmp_path / "rep2" / "strip_house_a_regular.jpg").stat().st_size > 1000
    assert (tmp_path / "rep2" / "strip_house_d_occlusion_modeled.jpg").exists()
    assert main(["evaluate", str(root), "--variants", "nope"]) == 1
    assert main(["render-sequence", str(root), "--variants", "x"]) == 1


def test_demo(tmp_path, capsys):
    from conftest import osmesa_available

    if not osmesa_available():
        pytest.skip("OSMesa missing")
    assert main(["demo", "--frames", "12", "--out", str(tmp_path / "demo")]) == 0
    out = capsys.readouterr().out
    assert "success" in out and "ms/frame" in out
    assert (tmp_path / "demo" / "overlay.mp4").stat().st_size > 1000
    assert (tmp_path / "demo" / "overlay_strip.png").stat().st_size > 1000
