"""Evaluation runs in worker processes and on a Dask cluster give the serial results."""
import numpy as np
import pytest
from test_real_inputs import MESHES

from rbot.bench.evaluate import evaluate
from rbot.cli.evaluate import ScorerFactory, TrackerFactory
from rbot.errors import InputError
from rbot.templates import TemplateConfig

TCFG = TemplateConfig(n_divides=2)


def _run(root, **kw):
    return evaluate(TrackerFactory("srt3d", template_config=TCFG,
                                   **{"motion.prediction": True, "recovery.enabled": True}), root,
                    variants=["a_regular", "c_noisy"],
                    progress=False, make_scorer=ScorerFactory(symmetry={"house": (0.0, 0.0, 1.0)}), **kw)


def _same(a, b):
    assert [(r.object, r.variant) for r in a] == [(r.object, r.variant) for r in b]
    for ra, rb in zip(a, b):
        for key in ("success", "translation_error_m", "rotation_error_deg", "confidence", "lost", "iou",
                    "success_sym"):
            assert ra.per_frame.get(key) == rb.per_frame.get(key), (ra.object, ra.variant, key)
        assert all(np.array_equal(x, y) for x, y in zip(ra.per_frame["T_est"], rb.per_frame["T_est"]))
        assert (ra.success_5, ra.resets) == (rb.success_5, rb.resets)
    assert any("success_sym" in r.per_frame for r in a)  # the symmetry-aware score was compared too


def test_workers_give_the_serial_results(four_runs, tmp_path):
    serial = _run(four_runs)  # also fills the template cache the workers read
    parallel = _run(four_runs, workers=2, out_dir=tmp_path / "report")
    assert len(serial) == 4
    _same(serial, parallel)
    assert (tmp_path / "report" / "report.md").stat().st_size > 0


def test_dask_local_cluster_gives_the_serial_results(four_runs):
    distributed = pytest.importorskip("distributed")
    serial = _run(four_runs, resets=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        on_dask = _run(four_runs, resets=False, scheduler=cluster.scheduler_address)
    _same(serial, on_dask)


class _Failing(TrackerFactory):
    def __call__(self, ds, obj, variant):
        if obj == "house":
            raise InputError("house refused on purpose")
        return super().__call__(ds, obj, variant)


def test_an_error_in_a_worker_reaches_the_caller(four_runs):
    with pytest.raises(InputError, match="house refused on purpose"):
        evaluate(_Failing("srt3d", template_config=TCFG), four_runs, variants=["a_regular"], progress=False,
                 workers=2)


def test_bad_execution_arguments_are_refused_before_any_run(four_runs):
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(InputError, match="workers must be an integer"):
            evaluate(TrackerFactory("srt3d"), four_runs, progress=False, workers=bad)
    with pytest.raises(InputError, match="picklable"):
        factory = TrackerFactory("srt3d", template_config=TCFG)
        evaluate(lambda ds, o, v: factory(ds, o, v), four_runs, variants=["a_regular"], progress=False, workers=2)
    pytest.importorskip("distributed")
    with pytest.raises(InputError, match="cannot reach the Dask scheduler"):
        evaluate(TrackerFactory("srt3d"), four_runs, progress=False, scheduler="tcp://127.0.0.1:9")
    with pytest.raises(InputError, match="scheduler address"):
        evaluate(TrackerFactory("srt3d"), four_runs, progress=False, scheduler="  ")


def test_cli_workers_option(four_runs, tmp_path, capsys):
    from rbot.cli import main

    assert main(["evaluate", str(four_runs), "--workers", "0", "--quiet"]) == 1
    assert "workers must be an integer" in capsys.readouterr().err


def test_rendering_in_workers_writes_the_serial_frames(tmp_path):
    """render-sequence --workers: the objects rendered in two processes give the same files."""
    from conftest import osmesa_available

    if not osmesa_available():
        pytest.skip("OSMesa is not installed")
    from rbot.bench.sequence import SequenceSpec, write_sequence
    from rbot.cli.common import centred_body as _centred_body

    bodies = {n: _centred_body(MESHES / f"{n}.obj", "m", True) for n in ("house", "mug")}
    occ = _centred_body(MESHES / "lbracket.obj", "m", True)
    spec = SequenceSpec(n_frames=3, variants=("a_regular", "c_noisy"), seed=2)
    write_sequence(tmp_path / "serial", bodies, occ, spec, progress=False)
    write_sequence(tmp_path / "workers", bodies, occ, spec, progress=False, workers=2)
    files = sorted(p.relative_to(tmp_path / "serial") for p in (tmp_path / "serial").rglob("*") if p.is_file())
    assert len(files) == 4 + 2 * 7  # two pose files, camera, occluder; per object 2 variants x 3 frames, its mesh
    for f in files:
        assert (tmp_path / "serial" / f).read_bytes() == (tmp_path / "workers" / f).read_bytes(), f
    with pytest.raises(InputError, match="workers must be an integer"):
        write_sequence(tmp_path / "x", bodies, occ, spec, progress=False, workers=0)
    assert not (tmp_path / "x").exists()  # refused before anything was written
