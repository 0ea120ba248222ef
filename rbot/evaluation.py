"""RBOT-protocol evaluation of any tracker on a dataset in the RBOT, BCOT or BOP layout.

A tracker offers `reset(frame, T_camera_body)` (forget everything, initialise the colour model
from `frame` at that pose) and `track(frame, T_camera_body)` returning an object with a
`T_camera_body` attribute (or a 4x4 array).  A two-body tracker for "modeled occlusion" takes
and returns lists of poses and has `n_bodies == 2`; `reset` then takes lists and `which`.
The runner uses the tracker only through these calls.
"""
from __future__ import annotations

import csv
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .dataset import VARIANTS, open_dataset
from .errors import DatasetError, InputError
from .metrics import add_error, pose_errors

MODELED = "d_occlusion_modeled"


class StaticTracker:
    """Baseline: returns the pose it was given. Its success rate is the floor for real trackers."""

    n_bodies = 1

    def reset(self, frame=None, T_camera_body=None):
        pass

    def track(self, frame, T_camera_body):
        return np.array(T_camera_body, dtype=np.float64)


class RecordingTracker:
    """Wraps a tracker and keeps every TrackResult it returns (for overlays and analyses)."""

    def __init__(self, tracker):
        self.tracker = tracker
        self.results = []

    def reset(self, frame=None, T_camera_body=None):
        self.tracker.reset(frame, T_camera_body)

    def track(self, frame, T_camera_body):
        res = self.tracker.track(frame, T_camera_body)
        self.results.append(res)
        return res


def _pose_of(result):
    T = getattr(result, "T_camera_body", result)
    return np.asarray(T, dtype=np.float64)


@dataclass
class RunResult:
    object: str
    variant: str
    frame_step: int
    n_frames: int
    success_5: float
    success_2: float
    mean_translation_error_mm: float
    mean_rotation_error_deg: float
    resets: int
    ms_median: float
    ms_p95: float
    add_01d: float
    recoveries: int = 0
    per_frame: dict = field(default_factory=dict, repr=False)

    def summary(self) -> dict:
        d = asdict(self)
        d.pop("per_frame")
        return d


def run_sequence(tracker, dataset, obj: str, variant: str, frame_step: int = 1,
                 vertices: np.ndarray | None = None, diameter: float | None = None, progress=None,
                 resets: bool = True, max_frames: int | None = None) -> RunResult:
    """Run the RBOT protocol on one object x variant (variant MODELED tracks the occluder too).

    resets=False is the user's protocol: no ground-truth resets after frame 0; `resets` in the
    result then counts losses (a success followed by a failure) and `recoveries` the reverse."""
    modeled = variant == MODELED
    img_variant = "d_occlusion" if modeled else variant
    gt = dataset.poses_of(obj, img_variant)
    gt2 = dataset.poses_second
    if modeled and gt2 is None:
        raise DatasetError(f"{variant} needs the occluder's trajectory (poses_second.txt), which this dataset lacks")
    check_run_arguments(len(gt), frame_step, max_frames)
    n_frames = len(gt) if max_frames is None else min(len(gt), max_frames + 1)
    idx = list(range(0, n_frames, frame_step))
    dataset.check_frames(obj, img_variant, idx)
    frame = dataset.frame(obj, img_variant, idx[0])
    if modeled:
        tracker.reset(frame, [gt[idx[0]], gt2[idx[0]]])
        poses = [gt[idx[0]].copy(), gt2[idx[0]].copy()]
    else:
        tracker.reset(frame, gt[idx[0]])
        pose = gt[idx[0]].copy()
    et, er, ok5, ok2, ms, adds, conf, lost, est = [], [], [], [], [], [], [], [], []
    n_resets = 0
    recoveries = 0
    for i in idx[1:]:
        frame = dataset.frame(obj, img_variant, i)
        t0 = time.perf_counter()
        if modeled:
            res = tracker.track(frame, poses)
            poses = [_pose_of(r) for r in res]
            pose = poses[0]
            res = res[0]
        else:
            res = tracker.track(frame, pose)
            pose = _pose_of(res)
        ms.append((time.perf_counter() - t0) * 1000.0)
        est.append(pose.copy())
        conf.append(float(getattr(res, "confidence", np.nan)))
        lost.append(bool(getattr(res, "lost", False)))
        e_t, e_r = pose_errors(pose, gt[i])
        et.append(e_t)
        er.append(e_r)
        ok5.append(e_t <= 0.05 and e_r <= 5.0)
        ok2.append(e_t <= 0.02 and e_r <= 2.0)
        if vertices is not None and diameter:
            adds.append(add_error(pose, gt[i], vertices) <= 0.1 * diameter)
        if not resets:
            if len(ok5) > 1 and ok5[-2] and not ok5[-1]:
                n_resets += 1
            elif len(ok5) > 1 and not ok5[-2] and ok5[-1]:
                recoveries += 1
        elif modeled:
            e2t, e2r = pose_errors(poses[1], gt2[i])
            if not ok5[-1]:
                n_resets += 1
                poses[0] = gt[i].copy()
                tracker.reset(frame, [gt[i], poses[1]], which=0)
            if e2t > 0.05 or e2r > 5.0:  # the occluder is reset independently
                poses[1] = gt2[i].copy()
                tracker.reset(frame, [poses[0], gt2[i]], which=1)
        elif not ok5[-1]:
            n_resets += 1
            pose = gt[i].copy()
            tracker.reset(frame, pose)
        if progress is not None:
            progress.update(1)
    ms_a = np.array(ms) if ms else np.zeros(1)
    return RunResult(
        object=obj, variant=variant, frame_step=frame_step, n_frames=len(et),
        success_5=float(np.mean(ok5)), success_2=float(np.mean(ok2)),
        mean_translation_error_mm=float(np.mean(et) * 1000), mean_rotation_error_deg=float(np.mean(er)),
        resets=n_resets, recoveries=recoveries, ms_median=float(np.median(ms_a)), ms_p95=float(np.percentile(ms_a, 95)),
        add_01d=float(np.mean(adds)) if adds else float("nan"),
        per_frame={"frame": idx[1:], "translation_error_m": et, "rotation_error_deg": er, "success": ok5, "ms": ms,
                   "confidence": conf, "lost": lost, "T_est": est})


def check_run_arguments(n_frames: int, frame_step: int, max_frames: int | None) -> None:
    """Refuse a frame step or frame limit that scores no frame of an n_frames sequence."""
    for name, v in (("frame_step", frame_step), ("max_frames", max_frames)):
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer))):
            raise InputError(f"{name} must be an integer, got {v!r}")
    if frame_step < 1:
        raise InputError(f"frame step must be >= 1 (1 = every frame), got {frame_step}")
    if max_frames is not None and max_frames < 1:
        raise InputError(f"max frames must be >= 1, got {max_frames}")
    if frame_step >= n_frames:
        raise InputError(f"frame step {frame_step} leaves no frame to score: the sequence has {n_frames} frames "
                         f"(frame 0 initialises); use a step below {n_frames}")


def sequences(ds, objects=None, variants=None) -> list[tuple[str, str]]:
    """(object, variant) pairs to run: every object's variants, or the requested subset (RBOT's
    MODELED variant is run for RBOT datasets with an occluder)."""
    have = ds.objects
    if not have:
        raise DatasetError(f"{ds.root}: the dataset holds no objects (no meshes/sequences found)")
    objects = list(objects) if objects else have
    unknown = [o for o in objects if o not in have]
    if unknown:
        raise InputError(f"objects {unknown} are not in {ds.root}; it holds {have}")
    pairs = []
    for o in objects:
        avail = ds.variants_of(o)
        if ds.format == "rbot" and ds.poses_second is not None:
            avail = avail + [MODELED]
        want = list(variants) if variants else ds.variants_of(o)
        bad = [v for v in want if v not in avail]
        if bad:
            raise InputError(f"variants {bad} are not available for {o}; use {avail}")
        pairs += [(o, v) for v in want]
    return pairs


def evaluate(make_tracker, root, objects=None, variants=None, frame_step: int = 1, out_dir=None,
             make_vertices=None, progress: bool = True, label: str = "tracker", resets: bool = True,
             max_frames: int | None = None, format: str = "auto") -> list[RunResult]:
    """Run `make_tracker(dataset, obj, variant)` over objects x variants and write the report.

    root: a dataset (RBOT, BCOT or BOP layout; `format` 'auto' detects it) or an opened dataset.
    variants may include MODELED ('d_occlusion_modeled'); the factory then returns a two-body tracker.
    make_vertices(dataset, obj) -> ((N, 3) vertices in metres, diameter) enables ADD."""
    ds = root if hasattr(root, "poses_of") else open_dataset(root, format)
    pairs = sequences(ds, objects, variants)
    lengths = [len(ds.poses_of(o, "d_occlusion" if v == MODELED else v)) for o, v in pairs]
    for n in lengths:
        check_run_arguments(n, frame_step, max_frames)
    if out_dir is not None:
        from .safefile import check_output_dir

        check_output_dir(out_dir, what="report folder")
    n_total = sum(len(range(0, n if max_frames is None else min(n, max_frames + 1), frame_step)) - 1 for n in lengths)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_total, desc=f"evaluate {label}", unit="frame")
    results = []
    vertices = {}
    for obj, v in pairs:
        if make_vertices is not None and obj not in vertices:
            vertices[obj] = make_vertices(ds, obj)
        verts, diam = vertices.get(obj, (None, None))
        tracker = make_tracker(ds, obj, v)
        results.append(run_sequence(tracker, ds, obj, v, frame_step, verts, diam, progress=bar, resets=resets,
                                    max_frames=max_frames))
    if bar is not None:
        bar.close()
    if out_dir is not None:
        write_report(results, out_dir, label=label)
    return results


def _variant_order(results) -> list[str]:
    """RBOT's variants in RBOT's order, then any other (BCOT/BOP scenes) in sorted order."""
    seen = {r.variant for r in results}
    known = [v for v in list(VARIANTS) + [MODELED] if v in seen]
    return known + sorted(seen - set(known))


def markdown_table(results: list[RunResult], key: str = "success_5", scale: float = 100.0, fmt: str = "{:.1f}") -> str:
    """Objects x variants table of `key` with per-variant means and the overall mean."""
    objects = sorted({r.object for r in results})
    variants = _variant_order(results)
    get = {(r.object, r.variant): getattr(r, key) * scale for r in results}
    lines = ["| object | " + " | ".join(variants) + " | mean |", "|---" * (len(variants) + 2) + "|"]
    for o in objects:
        vals = [get.get((o, v), float("nan")) for v in variants]
        lines.append(f"| {o} | " + " | ".join(fmt.format(x) for x in vals) + f" | {fmt.format(np.nanmean(vals))} |")
    means = [np.nanmean([get.get((o, v), np.nan) for o in objects]) for v in variants]
    lines.append("| **mean** | " + " | ".join(fmt.format(x) for x in means) + f" | **{fmt.format(np.nanmean(means))}** |")
    return "\n".join(lines)


def write_report(results: list[RunResult], out_dir, label: str = "tracker") -> Path:
    """report.md (tables), results.json and results.csv (every number), per-frame CSV, PNG plots."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = [f"# Evaluation: {label}", "", f"frame step {results[0].frame_step}, {results[0].n_frames} frames per run", "",
          "## Success rate (%), 5 cm / 5 deg", markdown_table(results), "",
          "## Success rate (%), 2 cm / 2 deg", markdown_table(results, "success_2"), "",
          "## Resets (RBOT protocol) or losses (no-reset protocol)", markdown_table(results, "resets", 1.0, "{:.0f}"), "",
          "## Recoveries without a reset (no-reset protocol)", markdown_table(results, "recoveries", 1.0, "{:.0f}"), "",
          "## Mean translation error (mm)", markdown_table(results, "mean_translation_error_mm", 1.0), "",
          "## Mean rotation error (deg)", markdown_table(results, "mean_rotation_error_deg", 1.0), "",
          "## Time per frame, median / p95 (ms)"]
    md += ["| object | variant | median | p95 |", "|---|---|---|---|"]
    md += [f"| {r.object} | {r.variant} | {r.ms_median:.2f} | {r.ms_p95:.2f} |" for r in results]
    from .io import atomic_write_text
    from .safefile import atomic_path

    atomic_write_text(out / "report.md", "\n".join(md) + "\n")
    atomic_write_text(out / "results.json", json.dumps([r.summary() for r in results], indent=1))
    with atomic_path(out / "results.csv") as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(results[0].summary()))
        w.writeheader()
        for r in results:
            w.writerow(r.summary())
    with atomic_path(out / "per_frame.csv") as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["object", "variant", "frame", "translation_error_m", "rotation_error_deg", "success", "ms",
                    "confidence", "lost"])
        for r in results:
            pf = r.per_frame
            for k in range(len(pf["frame"])):
                w.writerow([r.object, r.variant, pf["frame"][k], f"{pf['translation_error_m'][k]:.6f}",
                            f"{pf['rotation_error_deg'][k]:.4f}", int(pf["success"][k]), f"{pf['ms'][k]:.3f}",
                            f"{pf['confidence'][k]:.4f}", int(pf["lost"][k])])
    plot_results(results, out)
    return out


def _save(fig, path: Path, dpi: int) -> None:
    from .safefile import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix[1:])


def plot_results(results: list[RunResult], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for r in results:
        pf = r.per_frame
        axes[0].plot(pf["frame"], np.array(pf["translation_error_m"]) * 1000, lw=0.7, label=f"{r.object}/{r.variant}")
        axes[1].plot(pf["frame"], pf["rotation_error_deg"], lw=0.7)
    axes[0].axhline(50, color="k", ls="--", lw=0.8)
    axes[1].axhline(5, color="k", ls="--", lw=0.8)
    axes[0].set_ylabel("translation error (mm)")
    axes[1].set_ylabel("rotation error (deg)")
    axes[1].set_xlabel("frame")
    axes[0].set_yscale("log")
    axes[1].set_yscale("log")
    axes[0].set_ylim(bottom=0.1)
    axes[1].set_ylim(bottom=0.01)
    if len(results) <= 12:
        axes[0].legend(fontsize=6, ncol=3)
    fig.tight_layout()
    _save(fig, out / "error_over_time.png", dpi=80)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(10, 2 + 0.25 * len(results)))
    for k, r in enumerate(results):
        s = np.array(r.per_frame["success"], dtype=float)
        ax.imshow(s[None, :], aspect="auto", cmap="RdYlGn", vmin=0, vmax=1,
                  extent=(r.per_frame["frame"][0], r.per_frame["frame"][-1], k - 0.4, k + 0.4))
    ax.set_yticks(range(len(results)))
    ax.set_yticklabels([f"{r.object}/{r.variant} {100 * r.success_5:.1f}%" for r in results], fontsize=7)
    ax.set_ylim(-0.6, len(results) - 0.4)
    ax.set_xlabel("frame (green: success, red: failure and reset)")
    fig.tight_layout()
    _save(fig, out / "success_per_frame.png", dpi=110)
    plt.close(fig)
    variants = _variant_order(results)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    means = [100 * np.mean([r.success_5 for r in results if r.variant == v]) for v in variants]
    ax.bar(range(len(variants)), means, color="tab:blue")
    for k, m in enumerate(means):
        ax.text(k, m + 1, f"{m:.1f}", ha="center", fontsize=8)
    ax.set_xticks(range(len(variants)))
    ax.set_xticklabels(variants, fontsize=8)
    ax.set_ylabel("success 5 cm / 5 deg (%)")
    ax.set_ylim(0, 105)
    fig.tight_layout()
    _save(fig, out / "success_per_variant.png", dpi=110)
    plt.close(fig)
