"""Where the runs of an evaluation (or the objects of a rendered dataset) execute: in this process,
in worker processes on this machine (`workers=N`, concurrent.futures with spawned processes), or on
a Dask distributed cluster (`scheduler="tcp://host:8786"`). Every run is independent (its own
tracker, its own frames), so the results are the same as the serial run's, pose for pose; only the
measured times differ.

A task is a RunTask: the dataset's root and format (each worker opens the files itself: on a
cluster they must be readable at the same path from every worker), the object and variant, and
the factories (picklable objects such as rbot.cli.evaluate.TrackerFactory).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from ..errors import InputError

MAX_WORKERS = 256


@dataclass
class RunTask:
    root: str
    format: str
    obj: str
    variant: str
    make_tracker: Any
    make_scorer: Any = None
    make_vertices: Any = None
    frame_step: int = 1
    resets: bool = True
    max_frames: int | None = None


def run_task(task: RunTask):
    """One (object, variant) run, in whichever process executes it: a protocol.RunResult."""
    from .layouts import open_dataset
    from .protocol import run_sequence

    ds = open_dataset(task.root, task.format)
    verts, diam = task.make_vertices(ds, task.obj) if task.make_vertices is not None else (None, None)
    scorer = task.make_scorer(ds, task.obj) if task.make_scorer is not None else None
    tracker = task.make_tracker(ds, task.obj, task.variant)
    return run_sequence(tracker, ds, task.obj, task.variant, task.frame_step, verts, diam, progress=None,
                        resets=task.resets, max_frames=task.max_frames, scorer=scorer)


def check_execution(workers: int = 1, scheduler: str | None = None) -> None:
    """Refuse a worker count or scheduler address that cannot work, before any run starts."""
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise InputError(f"workers must be an integer in 1..{MAX_WORKERS}, got {workers!r}")
    if scheduler is not None:
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise InputError(f"scheduler must be a Dask scheduler address such as tcp://127.0.0.1:8786, "
                             f"got {scheduler!r}")
        import importlib.util

        if importlib.util.find_spec("distributed") is None:
            raise InputError("--scheduler needs Dask distributed: pip install 'dask[distributed]' "
                             "(or pip install 'rbot[cluster]')")
        check_scheduler_address(scheduler)


def check_scheduler_address(scheduler: str) -> None:
    """Refuse a Dask scheduler address that is not [PROTOCOL://]HOST:PORT (what distributed would
    refuse with a bare ValueError, e.g. 'missing port number')."""
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.comm.registry import backends

    try:
        scheme, loc = parse_address(scheduler.strip())
        host, port = parse_host_port(loc) if scheme != "inproc" else (loc, 1)
        ok = scheme in backends and isinstance(port, int) and 1 <= port <= 65535
    except (ValueError, TypeError):
        ok = False
    if not ok:
        raise InputError(f"scheduler address {scheduler!r} is not PROTOCOL://host:port with a port in 1..65535 and "
                         f"PROTOCOL one of {', '.join(sorted(backends))}, e.g. tcp://127.0.0.1:8786 (the address "
                         "`dask scheduler` prints)")


def run_tasks(tasks: list, workers: int = 1, scheduler: str | None = None,
              on_done: Callable[[int, Any], None] | None = None, fn: Callable = run_task) -> list:
    """fn(task) for every task (default run_task: RunResults), in their order. on_done(index, result)
    is called as each finishes (progress bars, resumable studies); an exception in a task is raised
    here once the others have been stopped. fn must be a module-level function (sent by name)."""
    check_execution(workers, scheduler)
    if scheduler is not None:
        return _on_dask(tasks, scheduler, on_done, fn)
    if workers == 1 or len(tasks) <= 1:
        out = []
        for i, t in enumerate(tasks):
            out.append(fn(t))
            if on_done is not None:
                on_done(i, out[-1])
        return out
    _check_picklable(tasks[0])
    return _on_processes(tasks, min(workers, len(tasks)), on_done, fn)


def _check_picklable(task) -> None:
    import pickle

    try:
        pickle.dumps(task)
    except (pickle.PicklingError, AttributeError, TypeError) as e:
        raise InputError(f"the tracker or scorer factory cannot be sent to worker processes ({e}); pass a "
                         "picklable object (a module-level function or class instance such as "
                         "rbot.cli.evaluate.TrackerFactory), not a lambda or a nested function, or use "
                         "workers=1") from None


def _on_processes(tasks, workers, on_done, fn):
    import multiprocessing
    from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait

    # spawn, not fork: a forked child would inherit numba's and OpenCV's thread pools mid-state
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(fn, t) for t in tasks]
        index = {f: i for i, f in enumerate(futures)}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_EXCEPTION)
            for f in done:
                if f.exception() is not None:
                    for p in pending:
                        p.cancel()
                    raise f.exception()
                if on_done is not None:
                    on_done(index[f], f.result())
        return [f.result() for f in futures]


def _on_dask(tasks, scheduler, on_done, fn):
    from distributed import Client, as_completed

    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError, ValueError) as e:
        raise InputError(f"cannot reach the Dask scheduler at {scheduler} ({e}); start one with "
                         "`dask scheduler` and workers with `dask worker ADDRESS`, or run without "
                         "--scheduler") from None
    try:
        futures = [client.submit(fn, t, pure=False) for t in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        for f in as_completed(futures):
            if f.status == "error":
                for p in futures:
                    p.cancel()
                f.result()  # raises the run's exception here
            if on_done is not None:
                on_done(index[f.key], f.result())
        return [f.result() for f in futures]
    finally:
        client.close()
