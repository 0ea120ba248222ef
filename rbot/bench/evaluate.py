"""evaluate(): a tracker over the sequences of a dataset (in this process, worker processes or a
Dask cluster: rbot.bench.parallel), scored by the protocol (rbot.bench.protocol) and written as a
report (rbot.bench.report)."""
from __future__ import annotations

from .layouts import open_dataset
from .parallel import RunTask, check_execution, run_tasks
from .protocol import MODELED, RunResult, check_run_arguments, run_sequence, sequences
from .report import write_report


def evaluate(make_tracker, root, objects=None, variants=None, frame_step: int = 1, out_dir=None,
             make_vertices=None, progress: bool = True, label: str = "tracker", resets: bool = True,
             max_frames: int | None = None, format: str = "auto", make_scorer=None, workers: int = 1,
             scheduler: str | None = None) -> list[RunResult]:
    """Run `make_tracker(dataset, obj, variant)` over objects x variants and write the report.

    root: a dataset (RBOT, BCOT or BOP layout; `format` 'auto' detects it) or an opened dataset.
    variants may include MODELED ('d_occlusion_modeled'); the factory then returns a two-body tracker.
    make_vertices(dataset, obj) -> ((N, 3) vertices in metres, diameter) enables ADD;
    make_scorer(dataset, obj) -> rbot.bench.metrics.Scorer adds ADD-S, symmetry-aware success and IoU.
    workers=N runs the sequences in N processes, scheduler='tcp://host:port' on a Dask cluster
    (rbot.bench.parallel; the factories must then be picklable); the poses are the same as serially."""
    check_execution(workers, scheduler)
    ds = root if hasattr(root, "poses_of") else open_dataset(root, format)
    pairs = sequences(ds, objects, variants)
    lengths = [len(ds.poses_of(o, "d_occlusion" if v == MODELED else v)) for o, v in pairs]
    for n in lengths:
        check_run_arguments(n, frame_step, max_frames)
    if out_dir is not None:
        from ..safefile import check_output_dir

        check_output_dir(out_dir, what="report folder")
    n_total = sum(len(range(0, n if max_frames is None else min(n, max_frames + 1), frame_step)) - 1 for n in lengths)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_total, desc=f"evaluate {label}", unit="frame")
    tasks = [RunTask(str(ds.root), ds.format, obj, v, make_tracker, make_scorer, make_vertices, frame_step, resets,
                     max_frames) for obj, v in pairs]
    if workers == 1 and scheduler is None:
        results = _serial(tasks, ds, bar)
    else:
        results = run_tasks(tasks, workers, scheduler,
                            on_done=None if bar is None else (lambda i, r: bar.update(r.n_frames)))
    if bar is not None:
        bar.close()
    if out_dir is not None:
        write_report(results, out_dir, label=label, resets=resets)
    return results


def _serial(tasks, ds, bar) -> list[RunResult]:
    """The runs in this process, on the already opened dataset, vertices and scorers built once per object."""
    results, vertices, scorers = [], {}, {}
    for t in tasks:
        if t.make_vertices is not None and t.obj not in vertices:
            vertices[t.obj] = t.make_vertices(ds, t.obj)
        if t.make_scorer is not None and t.obj not in scorers:
            scorers[t.obj] = t.make_scorer(ds, t.obj)
        verts, diam = vertices.get(t.obj, (None, None))
        results.append(run_sequence(t.make_tracker(ds, t.obj, t.variant), ds, t.obj, t.variant, t.frame_step, verts,
                                    diam, progress=bar, resets=t.resets, max_frames=t.max_frames,
                                    scorer=scorers.get(t.obj)))
    return results
