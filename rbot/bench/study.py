"""Parameter studies: a grid of TrackerConfig overrides x datasets x protocols, run as one pool of
sequence tasks (rbot.bench.parallel: this process, worker processes or a Dask cluster), written as
one table (study.md, study.csv) and one plot (study.png). Resumable: every finished run (one
configuration on one dataset under one protocol) is kept in OUT/runs/<key>.json as soon as its
last sequence ends, and is skipped when the study is started again with the same arguments.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from .layouts import open_dataset
from .protocol import MODELED, check_run_arguments, sequences

PROTOCOLS = ("rbot", "no-resets")


def grid(axes: dict) -> list[dict]:
    """Every combination of the values of `axes` ({field: [values]}), in order; [{}] for no axis."""
    names = list(axes)
    for n in names:
        if not isinstance(axes[n], (list, tuple)) or not axes[n]:
            raise InputError(f"grid axis {n!r} needs a non-empty list of values, got {axes[n]!r}")
    return [dict(zip(names, combo)) for combo in itertools.product(*(axes[n] for n in names))]


def label_of(overrides: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in overrides.items()) or "(base)"


@dataclass
class StudyRun:
    overrides: dict   # the grid point (added to the base configuration)
    root: str
    protocol: str
    pairs: list       # (object, variant) of the dataset
    key: str = ""
    format: str = ""  # the dataset's layout (rbot, bcot, bop), found when planning

    @property
    def label(self) -> str:
        return label_of(self.overrides)


def _key(spec: dict) -> str:
    return hashlib.sha1(json.dumps(spec, sort_keys=True, default=list).encode()).hexdigest()[:16]


def plan(roots, axes: dict, base: dict, preset: str, protocols, frame_step: int, max_frames, objects, variants,
         check_config) -> list[StudyRun]:
    """The study's runs, validated before any work: every configuration by check_config(overrides)
    (raises on a bad value), every dataset opened and its sequences checked."""
    protocols = list(protocols)
    bad = [p for p in protocols if p not in PROTOCOLS]
    if bad or not protocols:
        raise InputError(f"protocols must be among {PROTOCOLS}, got {protocols}")
    points = grid(axes)
    # what each configuration resolves to (check_config's answer: the whole configuration and the
    # version of what runs it), so that a run kept from a build whose defaults differ is not reused
    resolved = [check_config({**base, **ov}) for ov in points]
    runs = []
    for root in roots:
        ds = open_dataset(root)
        pairs = sequences(ds, objects, variants)
        for o, v in pairs:
            check_run_arguments(len(ds.poses_of(o, "d_occlusion" if v == MODELED else v)), frame_step, max_frames)
        for ov, full in zip(points, resolved):
            for p in protocols:
                config = {**base, **ov} if full is None else full
                spec = dict(preset=preset, config=config, root=str(Path(root).resolve()), protocol=p,
                            frame_step=frame_step, max_frames=max_frames, pairs=pairs)
                runs.append(StudyRun(ov, str(root), p, pairs, _key(spec), ds.format))
    return runs


def summary(run: StudyRun, results) -> dict:
    """What a finished run keeps: per-sequence and mean success (RBOT rule, symmetry-aware where
    scored), losses and time per frame."""
    seqs = [dict(object=r.object, variant=r.variant, frames=r.n_frames, success=r.success_5,
                 success_sym=None if np.isnan(r.success_sym) else r.success_sym, resets=r.resets,
                 ms_median=r.ms_median) for r in results]
    sym = [s["success_sym"] if s["success_sym"] is not None else s["success"] for s in seqs]
    ms = np.concatenate([np.asarray(r.per_frame["ms"]) for r in results])
    return dict(key=run.key, label=run.label, overrides=run.overrides, root=run.root, protocol=run.protocol,
                success=float(np.mean([s["success"] for s in seqs])), success_sym=float(np.mean(sym)),
                losses=int(sum(s["resets"] for s in seqs)), ms_median=float(np.median(ms)), sequences=seqs)


def _is_summary(data, key: str) -> bool:
    """A kept summary as summary() writes it: the run's key, success rates in 0..1 (not NaN), a
    time per frame, the losses and the sequences."""
    def rate(v):
        return isinstance(v, float) and 0.0 <= v <= 1.0

    return (isinstance(data, dict) and data.get("key") == key and rate(data.get("success"))
            and rate(data.get("success_sym")) and isinstance(data.get("ms_median"), (int, float))
            and not isinstance(data.get("ms_median"), bool) and math.isfinite(data["ms_median"])
            and isinstance(data.get("losses"), int) and isinstance(data.get("sequences"), list))


def load_done(runs_dir: Path, run: StudyRun):
    """The kept summary of `run`, or None when it has not finished (a damaged file is run again)."""
    p = runs_dir / f"{run.key}.json"
    if not p.is_file():
        return None
    try:
        data = json.loads(p.read_text())
        if _is_summary(data, run.key):
            return data
    except (OSError, ValueError, UnicodeDecodeError, RecursionError):
        pass
    warnings.warn(f"{p} is damaged; that run is done again", stacklevel=2)
    return None


def column_names(roots) -> dict:
    """{root: its name in the table}: the folder name, with as many parent folders as it takes to tell
    two roots of the same folder name apart (a/data, b/data)."""
    roots = list(dict.fromkeys(roots))
    parts = {r: Path(r).parts or (str(r),) for r in roots}
    names = {}
    for r in roots:
        for k in range(1, len(parts[r]) + 1):
            tail = parts[r][-k:]
            if not any(o != r and parts[o][-k:] == tail for o in roots):
                break
        names[r] = str(Path(*tail)) if tail else str(r)
    if len(set(names.values())) < len(names):  # the same folder written two ways (x and x/)
        names = {r: str(r) for r in roots}
    return names


def write_outputs(out: Path, runs: list[StudyRun], done: dict) -> None:
    """study.md, study.csv and study.png from the summaries `done` ({key: summary})."""
    from ..safefile import atomic_path

    labels = list(dict.fromkeys(r.label for r in runs))
    cols = list(dict.fromkeys((r.root, r.protocol) for r in runs))
    names = column_names([root for root, _ in cols])
    cell = {(r.label, r.root, r.protocol): done.get(r.key) for r in runs}
    head = ["configuration"] + [f"{names[root]}, {'RBOT protocol' if p == 'rbot' else 'no resets'} (%)"
                                for root, p in cols] + ["symmetry-aware mean (%)", "median ms"]
    md = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    csv = [",".join(f'"{h}"' for h in head)]
    for lab in labels:
        got = [cell[(lab, root, p)] for root, p in cols]
        vals = [f"{100 * g['success']:.1f}" if g else "" for g in got]
        sym = [g["success_sym"] for g in got if g]
        ms = [g["ms_median"] for g in got if g]
        tail = [f"{100 * np.mean(sym):.1f}" if sym else "", f"{np.median(ms):.2f}" if ms else ""]
        md.append(f"| {lab} | " + " | ".join(vals + tail) + " |")
        csv.append(",".join([f'"{lab}"'] + vals + tail))
    for name, text in (("study.md", "\n".join(md) + "\n"), ("study.csv", "\n".join(csv) + "\n")):
        with atomic_path(out / name) as tmp:
            Path(tmp).write_text(text)
    _plot(out / "study.png", labels, cols, names, cell)


def _plot(path: Path, labels, cols, names, cell) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..safefile import atomic_path

    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(labels) * max(1, len(cols)) ** 0.5 + 3), 4.2))
    width = 0.8 / max(1, len(cols))
    x = np.arange(len(labels))
    for j, (root, p) in enumerate(cols):
        vals = [100 * cell[(lab, root, p)]["success"] if cell[(lab, root, p)] else np.nan for lab in labels]
        ax.bar(x + (j - (len(cols) - 1) / 2) * width, vals, width,
               label=f"{names[root]}, {'RBOT protocol' if p == 'rbot' else 'no resets'}")
    ax.set_xticks(x)
    ax.set_xticklabels(labels, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("success 5 cm / 5 deg (%)")
    ax.set_ylim(0, 115)
    ax.set_yticks(range(0, 101, 20))
    ax.legend(fontsize=8, loc="upper center", ncol=min(len(cols), 4), frameon=False)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    with atomic_path(path, ".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def run_study(out_dir, roots, axes: dict, make_factory, base: dict | None = None, preset: str = "srt3d",
              protocols=("rbot",), frame_step: int = 1, max_frames=None, objects=None, variants=None,
              make_scorer=None, workers: int = 1, scheduler=None, progress: bool = True, check_config=None) -> dict:
    """Run the study and write its outputs into out_dir; returns {key: summary} of every run.

    make_factory(config_overrides) -> picklable tracker factory(dataset, object, variant);
    check_config(overrides) raises on a bad configuration (default: accept)."""
    from ..safefile import atomic_path, check_output_dir
    from .parallel import RunTask, check_execution, run_tasks

    check_execution(workers, scheduler)
    base = dict(base or {})
    runs = plan(roots, axes, base, preset, protocols, frame_step, max_frames, objects, variants,
                check_config or (lambda ov: None))
    out = Path(out_dir)
    check_output_dir(out, what="study folder")
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    done = {r.key: d for r in runs if (d := load_done(runs_dir, r)) is not None}
    pending = [r for r in runs if r.key not in done]
    tasks, owner = [], []
    for k, r in enumerate(pending):
        factory = make_factory({**base, **r.overrides})
        for o, v in r.pairs:
            tasks.append(RunTask(str(Path(r.root).resolve()), r.format, o, v, factory, make_scorer, None, frame_step,
                                 r.protocol == "rbot", max_frames))
            owner.append(k)
    results = {k: {} for k in range(len(pending))}
    bar = None
    if progress and tasks:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), desc=f"study: {len(pending)} runs to do, {len(done)} kept", unit="sequence")

    def finished(i, result):
        k = owner[i]
        results[k][i] = result
        if bar is not None:
            bar.update(1)
        if len(results[k]) == len(pending[k].pairs):  # the run's last sequence: keep it now
            s = summary(pending[k], [results[k][j] for j in sorted(results[k])])
            with atomic_path(runs_dir / f"{pending[k].key}.json") as tmp:
                Path(tmp).write_text(json.dumps(s, indent=1))
            done[s["key"]] = s

    try:
        run_tasks(tasks, workers, scheduler, on_done=finished)
    finally:
        if bar is not None:
            bar.close()
    write_outputs(out, runs, done)
    return done
