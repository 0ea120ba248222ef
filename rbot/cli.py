"""The `rbot` command line: precompute, render-sequence, evaluate, demo."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import __version__
from .errors import RbotError


def _add_precompute(sub):
    p = sub.add_parser("precompute", help="compute and cache the sparse viewpoint model of a mesh")
    p.add_argument("mesh", help="mesh file (OBJ, PLY, STL, ...)")
    p.add_argument("--unit", required=True, help="mesh unit: mm, cm, m, or metres per unit (e.g. 0.001)")
    p.add_argument("-o", "--out", required=True, help="output template file (.npz)")
    p.add_argument("--n-divides", type=int, default=4, help="icosphere subdivisions (4 -> 2562 views)")
    p.add_argument("--n-points", type=int, default=200, help="contour points per view")
    p.add_argument("--sphere-radius", type=float, default=0.8, help="view distance in metres")
    p.add_argument("--image-size", type=int, default=2000, help="probe resolution of a view (px)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_precompute)


def _cmd_precompute(args) -> int:
    from .body import Body
    from .errors import InputError, TemplateFileError
    from .templates import TemplateConfig, generate_templates

    from .safefile import check_output_file

    out_path = check_output_file(args.out, inputs=[args.mesh], what="template file")
    if out_path.suffix.lower() != ".npz":
        raise InputError(f"template file {out_path} must end in .npz")
    if out_path.is_file():  # replace an rbot template file (even a damaged one), nothing else
        from .templates import Templates

        with open(out_path, "rb") as fh:
            is_zip = fh.read(4) == b"PK\x03\x04"
        try:
            Templates.load(out_path)
            ours = True
        except TemplateFileError as exc:
            ours = is_zip and "not an rbot template file" not in str(exc)
        if not ours:
            raise InputError(f"{out_path} exists and is not an rbot template file; rbot precompute will not "
                             "replace it: choose another name")
    cfg = TemplateConfig(n_divides=args.n_divides, n_points=args.n_points, sphere_radius=args.sphere_radius,
                         image_size=args.image_size, seed=args.seed)
    body = Body.from_file(args.mesh, args.unit)
    t0 = time.perf_counter()
    templates = generate_templates(body, cfg, progress=not args.quiet)
    seconds = time.perf_counter() - t0
    out = templates.save(args.out)
    size_mb = out.stat().st_size / 1e6
    print(f"{body.name}: {templates.n_views} views x {templates.n_points} points, diameter "
          f"{body.diameter * 1000:.1f} mm, {seconds:.1f} s, {out} ({size_mb:.1f} MB)")
    return 0


BUNDLED = Path(__file__).resolve().parent.parent / "meshes"


def _centred_body(path, unit, center: bool, name: str | None = None):
    """Body from a mesh file; center=True moves the origin to the bounding-box middle (as RBOT)."""
    import numpy as np
    import trimesh

    from .body import Body, _load_mesh_file, parse_unit

    if not center:
        return Body.from_file(path, unit, name=name)
    try:  # centre before Body's checks, so that a mesh far from its origin is accepted
        mesh = _load_mesh_file(Path(path))
    except Exception:
        mesh = None
    v = np.asarray(mesh.vertices, dtype=np.float64) * parse_unit(unit) if isinstance(mesh, trimesh.Trimesh) else None
    if v is None or len(v) == 0 or not np.isfinite(v).all():
        return Body.from_file(path, unit, name=name)  # Body gives the error message
    T = np.eye(4)
    T[:3, 3] = -0.5 * (v.min(axis=0) + v.max(axis=0))
    return Body.from_file(path, unit, T_body_mesh=T, name=name)


def unique_names(paths) -> list[str]:
    """Body names from mesh file stems; repeated stems get a suffix (_2, _3, ...)."""
    names, seen = [], {}
    for p in paths:
        stem = Path(p).stem
        seen[stem] = seen.get(stem, 0) + 1
        names.append(stem if seen[stem] == 1 else f"{stem}_{seen[stem]}")
    if len(set(names)) != len(names):  # a suffixed name equal to another file's stem
        names = [f"{n}_{k}" for k, n in enumerate(names)]
    return names


def _add_render_sequence(sub):
    p = sub.add_parser("render-sequence", help="render RBOT-style sequences with ground truth (pyrender/OSMesa)")
    p.add_argument("root", help="output folder (RBOT layout)")
    p.add_argument("--mesh", action="append", default=None,
                   help="mesh file to render (repeatable; default: the bundled meshes)")
    p.add_argument("--unit", default="m", help="unit of the --mesh files (mm, cm, m or metres per unit)")
    p.add_argument("--no-center", action="store_true", help="keep the mesh origin (default: bounding-box middle)")
    p.add_argument("--occluder", default=str(BUNDLED / "lbracket.obj"), help="occluder mesh (metres)")
    p.add_argument("--frames", type=int, default=1001, help="frames per sequence, including frame 0")
    p.add_argument("--frame-step", type=int, default=1, help="keep every k-th pose of the trajectory (k x the motion)")
    p.add_argument("--variants", nargs="+", default=None, help="subset of a_regular b_dynamiclight c_noisy d_occlusion")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--procedural-background", action="store_true", help="no photographs")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_render_sequence)


def _cmd_render_sequence(args) -> int:
    from .dataset import VARIANTS
    from .errors import InputError
    from .sequence import SequenceSpec, motion_statistics, write_sequence

    variants = tuple(args.variants or VARIANTS)
    bad = [v for v in variants if v not in VARIANTS]
    if bad:
        raise InputError(f"unknown variants {bad}; use {list(VARIANTS)}")
    if args.frames < 2 or args.frame_step < 1:
        raise InputError("--frames must be >= 2 and --frame-step >= 1")
    from .safefile import check_output_dir

    paths = args.mesh or [str(p) for p in sorted(BUNDLED.glob("*.obj"))]
    check_output_dir(args.root, inputs=paths + [args.occluder], what="sequence folder")
    unit = args.unit if args.mesh else "m"
    bodies = {}
    for path, name in zip(paths, unique_names(paths)):
        b = _centred_body(path, unit, not args.no_center, name)
        bodies[b.name] = b
    occluder = _centred_body(args.occluder, "m", True)
    spec = SequenceSpec(n_frames=args.frames, frame_step=args.frame_step, seed=args.seed, variants=variants,
                        photo_background=not args.procedural_background)
    t0 = time.perf_counter()
    root = write_sequence(args.root, bodies, occluder, spec, progress=not args.quiet)
    from .dataset import read_poses

    st = motion_statistics(read_poses(Path(root) / "poses_first.txt"), max(b.diameter for b in bodies.values()))
    print(f"{root}: {len(bodies)} objects x {len(variants)} variants x {args.frames} frames in "
          f"{time.perf_counter() - t0:.0f} s; motion per frame {st['translation_mm']['mean']:.1f} mm / "
          f"{st['rotation_deg']['mean']:.1f} deg, depth {st['depth_m'][0]:.2f}-{st['depth_m'][1]:.2f} m, "
          f"border crossing {100 * st['border_fraction']:.1f} % of frames")
    return 0


def make_tracker_factory(preset: str, progress: bool = False, mesh_unit=None, template_config=None, **overrides):
    """factory(dataset, object, variant) -> tracker for rbot.evaluation (templates cached on disk);
    mesh_unit: unit of the dataset's meshes (default: the format's, millimetres); overrides are
    TrackerConfig fields (e.g. motion_prediction=True)."""
    from .body import Body
    from .evaluation import MODELED, StaticTracker
    from .templates import TemplateConfig, cached_templates
    from .tracker import PRESETS, MultiTracker, Tracker

    cache = {}
    tcfg = template_config or TemplateConfig()
    cfg = PRESETS[preset](**overrides) if preset != "static" else None  # validated before any work

    def templates_of(ds, path, name):
        if path not in cache:
            b = Body.from_file(path, mesh_unit if mesh_unit is not None else ds.mesh_unit, name=name)
            cache[path] = (b, cached_templates(b, tcfg, progress=progress))
        return cache[path]

    def factory(ds, obj, variant):
        if preset == "static":
            return StaticTracker()
        body, t = templates_of(ds, ds.mesh_path(obj), obj)
        if variant == MODELED:
            body2, t2 = templates_of(ds, ds.occluder_mesh_path(), "occluder")
            return MultiTracker([body, body2], [t, t2], ds.camera_of(obj, "d_occlusion"), cfg)
        return Tracker(t, ds.camera_of(obj, variant), cfg)

    return factory


def _add_evaluate(sub):
    p = sub.add_parser("evaluate", help="score a tracker on a dataset (RBOT, BCOT or BOP layout; RBOT protocol)")
    p.add_argument("root", help="dataset root (RBOT, BCOT or BOP layout)")
    p.add_argument("--format", default="auto", choices=["auto", "rbot", "bcot", "bop"],
                   help="dataset layout (default: detected from the files)")
    p.add_argument("--objects", nargs="+", default=None)
    p.add_argument("--variants", nargs="+", default=None,
                   help="RBOT: a_regular b_dynamiclight c_noisy d_occlusion d_occlusion_modeled (default: all); "
                        "BCOT/BOP: scene names (default: every scene of each object)")
    p.add_argument("--frame-step", type=int, default=1)
    p.add_argument("--max-frames", type=int, default=None, help="score only frames 1..N of each sequence")
    p.add_argument("--mesh-unit", default=None,
                   help="unit of the dataset's meshes (default: millimetres, as RBOT, BCOT and BOP write them)")
    p.add_argument("--preset", default="srt3d", choices=["srt3d", "icg", "static"])
    p.add_argument("--out", default=None, help="report folder (default ROOT/results-PRESET-stepK)")
    p.add_argument("--prediction", action="store_true", help="constant-velocity motion prediction")
    p.add_argument("--recovery", action="store_true", help="search for the object again when lost")
    p.add_argument("--strips", action="store_true",
                   help="also write an overlay strip (8 frames with the estimated contour) per run")
    p.add_argument("--no-resets", action="store_true",
                   help="the user's protocol: no ground-truth resets after frame 0 (counts losses and recoveries)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_evaluate)


def _cmd_evaluate(args) -> int:
    import numpy as np

    from .dataset import VARIANTS, open_dataset
    from .errors import InputError
    from .evaluation import MODELED, check_run_arguments, evaluate, markdown_table, sequences
    from .safefile import check_output_dir

    ds = open_dataset(args.root, args.format)
    variants = args.variants
    if variants is None and ds.format == "rbot":
        variants = list(VARIANTS) + ([MODELED] if ds.poses_second is not None else [])
    pairs = sequences(ds, args.objects, variants)
    for o, v in pairs:
        check_run_arguments(ds.n_frames_of(o, "d_occlusion" if v == MODELED else v), args.frame_step, args.max_frames)
    if args.mesh_unit is not None:
        from .body import parse_unit

        parse_unit(args.mesh_unit)
    out = args.out or str(Path(args.root) / f"results-{args.preset}-step{args.frame_step}")
    check_output_dir(out, what="report folder")
    overrides = {}
    if args.prediction:
        overrides["motion_prediction"] = True
    if args.recovery:
        overrides["recovery"] = True
    if overrides and args.preset == "static":
        raise InputError("--prediction / --recovery need a real tracker preset, not 'static'")
    label = f"{args.preset}, step {args.frame_step}" + "".join(f", {k}" for k in overrides)
    label += ", no resets" if args.no_resets else ", RBOT protocol"
    factory = make_tracker_factory(args.preset, progress=not args.quiet, mesh_unit=args.mesh_unit, **overrides)
    res = evaluate(factory, ds, sorted({o for o, _ in pairs}), variants, args.frame_step, out_dir=out,
                   progress=not args.quiet, label=label, resets=not args.no_resets, max_frames=args.max_frames)
    print(markdown_table(res))
    if args.strips and args.preset != "static":
        _write_strips(res, ds, out, factory)

    ms = np.concatenate([r.per_frame["ms"] for r in res if r.variant != MODELED] or [[0.0]])
    print(f"time per frame (one body): median {np.median(ms):.2f} ms, p95 {np.percentile(ms, 95):.2f} ms; report in {out}")
    return 0


def _write_strips(results, ds, out, factory):
    """strip_<object>_<variant>.jpg: 8 evenly spaced frames with the estimated contour drawn."""
    import numpy as np

    from .dataset import write_frame
    from .evaluation import MODELED
    from .overlay import draw_contour, image_strip, label

    for r in results:
        tracker = factory(ds, r.object, r.variant)
        templates = tracker.trackers[0].templates if r.variant == MODELED else tracker.templates
        pf = r.per_frame
        picks = np.linspace(0, len(pf["frame"]) - 1, 8).astype(int)
        tiles = []
        for k in picks:
            i = pf["frame"][k]
            img = ds.frame(r.object, "d_occlusion" if r.variant == MODELED else r.variant, i)
            color = (0, 255, 0) if pf["success"][k] else (255, 0, 0)
            img = draw_contour(img, templates, pf["T_est"][k], ds.camera_of(r.object, r.variant if r.variant != MODELED
                                                                             else "d_occlusion"), color)
            tiles.append(label(img, f"{r.object} {r.variant} frame {i}"))
        write_frame(Path(out) / f"strip_{r.object}_{r.variant.replace('/', '_')}.jpg", image_strip(tiles, columns=4))


def _add_demo(sub):
    p = sub.add_parser("demo", help="render a short sequence of a bundled mesh, track it, write an overlay")
    p.add_argument("--mesh", default=str(BUNDLED / "drill.obj"))
    p.add_argument("--unit", default="m", help="unit of --mesh (the bundled meshes are in metres)")
    p.add_argument("--frames", type=int, default=150, help="frames to render, including frame 0 (>= 2)")
    p.add_argument("--out", default="demo_out")
    p.add_argument("--preset", default="srt3d", choices=["srt3d", "icg"])
    p.set_defaults(func=_cmd_demo)


def _cmd_demo(args) -> int:
    import numpy as np

    from .dataset import RbotDataset
    from .evaluation import RecordingTracker, run_sequence
    from .overlay import VideoWriter, confidence_color, draw_contour, image_strip, label
    from .sequence import SequenceSpec, write_sequence

    from .errors import InputError
    from .safefile import check_output_dir

    if args.frames < 2:
        raise InputError(f"--frames must be >= 2 (frame 0 initialises, the others are tracked), got {args.frames}")
    out = check_output_dir(args.out, inputs=[args.mesh], what="demo output folder")
    for name in ("overlay.mp4", "overlay_strip.png", "sequence"):
        if (out / name).exists() and ((out / name).is_dir() != (name == "sequence")):
            raise InputError(f"{out / name} exists and is not what the demo writes there; choose another --out")
    body = _centred_body(args.mesh, args.unit, True)
    occluder = _centred_body(BUNDLED / "lbracket.obj", "m", True)
    print(f"[demo] rendering {args.frames} frames of {body.name} (RBOT-style motion) into {out / 'sequence'}")
    write_sequence(out / "sequence", {body.name: body}, occluder,
                   SequenceSpec(n_frames=args.frames, variants=("a_regular",)), progress=True)
    ds = RbotDataset(out / "sequence")
    factory = make_tracker_factory(args.preset, progress=True)
    print("[demo] templates (cached after the first run) and tracking")
    tracker = factory(ds, body.name, "a_regular")
    recorder = RecordingTracker(tracker)
    r = run_sequence(recorder, ds, body.name, "a_regular")
    print(f"[demo] {body.name}: success {100 * r.success_5:.1f} % (5 cm / 5 deg), {r.resets} resets, "
          f"{r.ms_median:.2f} ms/frame median ({r.ms_p95:.2f} p95), mean error "
          f"{r.mean_translation_error_mm:.1f} mm / {r.mean_rotation_error_deg:.2f} deg")
    picks = set(np.linspace(1, len(recorder.results), 8).astype(int).tolist())
    strip = []
    with VideoWriter(out / "overlay.mp4", ds.camera.width, ds.camera.height, fps=15) as video:
        for k, (i, res) in enumerate(zip(r.per_frame["frame"], recorder.results), 1):
            img = draw_contour(ds.frame(body.name, "a_regular", i), tracker.templates, res.T_camera_body, ds.camera,
                               confidence_color(res.confidence))
            img = label(img, f"frame {i}  conf {res.confidence:.2f}")
            video.write(img)
            if k in picks:
                strip.append(img)
    from .dataset import write_frame

    write_frame(out / "overlay_strip.png", image_strip(strip, columns=4))
    print(f"[demo] overlay: {out / 'overlay.mp4'} and {out / 'overlay_strip.png'}")
    return 0


def _add_track(sub):
    p = sub.add_parser("track", help="track bodies through a video, an image folder or a live camera")
    p.add_argument("source", nargs="?", default=None, help="video file or folder of images")
    p.add_argument("--camera-index", type=int, default=None, help="read a live camera instead of a file")
    p.add_argument("--mesh", action="append", required=True, help="mesh file (repeat for several bodies)")
    p.add_argument("--unit", default="m", help="mesh unit: mm, cm, m or metres per unit")
    p.add_argument("--camera", required=True, help="camera file (JSON/YAML: fx fy cx cy width height)")
    p.add_argument("--init-pose", action="append", required=True,
                   help="initial T_camera_body per mesh (JSON, or a text file of 12/16 numbers)")
    p.add_argument("--pose-unit", default="m", help="unit of translations in text pose files")
    p.add_argument("--out", default="rbot_track_out", help="output folder (poses.jsonl)")
    p.add_argument("--overlay", default=None, help="write an overlay video (e.g. out.mp4)")
    p.add_argument("--show-confidence", action="store_true", help="print the confidence on the overlay")
    p.add_argument("--preset", default="srt3d", choices=["srt3d", "icg"])
    p.add_argument("--no-prediction", action="store_true",
                   help="start each frame from the last pose (default: constant-velocity prediction)")
    p.add_argument("--no-recovery", action="store_true",
                   help="do not search for a lost body (default: search around the last good pose)")
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--n-divides", type=int, default=4, help="template views: 10 * 4^n + 2 (cached on disk)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_track)


def _cmd_track(args) -> int:
    import json

    from .body import Body
    from .errors import InputError
    from .io import FrameSource, read_camera_file, read_pose_file
    from .overlay import VideoWriter, confidence_color, draw_contour, label
    from .safefile import atomic_path, check_output_dir, check_output_file
    from .templates import TemplateConfig, cached_templates
    from .tracker import PRESETS, MultiTracker, Tracker

    # 1. every argument and path, before any work
    if len(args.mesh) != len(args.init_pose):
        raise InputError(f"got {len(args.mesh)} --mesh and {len(args.init_pose)} --init-pose: give one pose per mesh")
    if args.source is None and args.camera_index is None:
        raise InputError("give a video file or image folder, or --camera-index N")
    if args.source is not None and args.camera_index is not None:
        raise InputError("give either a video file / image folder or --camera-index, not both")
    if args.max_frames is not None and args.max_frames < 1:
        raise InputError(f"--max-frames must be >= 1, got {args.max_frames}")
    if args.source is not None and not Path(args.source).exists():
        raise InputError(f"no such video file or image folder: {args.source}")
    inputs = [args.source, args.camera, *args.mesh, *args.init_pose]
    out = check_output_dir(args.out, inputs=inputs, what="--out folder")
    log_path = check_output_file(out / "poses.jsonl", inputs=inputs, what="pose log")
    if args.source is not None and Path(args.source).is_dir() and out.exists() and \
            Path(args.source).resolve() == out.resolve():
        raise InputError(f"--out {out} is the input image folder; choose another folder")
    if args.overlay:
        overlay = check_output_file(args.overlay, inputs=inputs + [log_path], what="--overlay video")
        if overlay.suffix.lower() not in (".mp4", ".avi", ".mov", ".mkv"):
            raise InputError(f"--overlay {overlay} needs a video suffix (.mp4, .avi, .mov, .mkv)")
        if overlay.resolve() == log_path.resolve():
            raise InputError("--overlay cannot be the pose log")
    cam = read_camera_file(args.camera)
    poses = [read_pose_file(p, args.pose_unit) for p in args.init_pose]
    names = unique_names(args.mesh)
    bodies = [Body.from_file(m, args.unit, name=n) for m, n in zip(args.mesh, names)]
    cfg = PRESETS[args.preset](motion_prediction=not args.no_prediction, recovery=not args.no_recovery)
    tcfg = TemplateConfig(n_divides=args.n_divides)
    source = FrameSource(args.source, args.camera_index)

    # 2. the work: outputs go to temporary files, renamed into place only when the run is complete
    templates = [cached_templates(b, tcfg, progress=not args.quiet) for b in bodies]
    tracker = Tracker(templates[0], cam, cfg) if len(bodies) == 1 else MultiTracker(bodies, templates, cam, cfg)
    undistort = tracker.prepare_frame if len(bodies) == 1 else tracker.trackers[0].prepare_frame
    draw_cam = cam.pinhole()
    video = None
    bar = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=len(source) or None, desc="track", unit="frame")
    n = 0
    t_track = 0.0
    try:
        with atomic_path(log_path) as tmp_log, open(tmp_log, "w") as log:
            for i, frame in enumerate(source):
                if args.max_frames is not None and i >= args.max_frames:
                    break
                if frame.shape[:2] != cam.shape:
                    raise InputError(f"frame {i} of {source.name} is {frame.shape[1]}x{frame.shape[0]} but the "
                                     f"camera file says {cam.width}x{cam.height}")
                t0 = time.perf_counter()
                if len(bodies) == 1:
                    if i == 0:
                        tracker.reset(frame, poses[0])
                    results = [tracker.track(frame, poses[0])]
                else:
                    if i == 0:
                        tracker.reset(frame, poses)
                    results = tracker.track(frame, poses)
                t_track += time.perf_counter() - t0
                poses = [r.T_camera_body for r in results]
                for b, r in zip(bodies, results):
                    log.write(json.dumps({"frame": i, "body": b.name, "T_camera_body": r.T_camera_body.tolist(),
                                          "confidence": round(r.confidence, 4), "lost": r.lost,
                                          "n_valid_lines": r.n_valid_lines}) + "\n")
                if args.overlay:
                    if video is None:
                        video = VideoWriter(args.overlay, cam.width, cam.height, source.fps)
                    img = undistort(frame) if cam.has_distortion else frame
                    for t, r in zip(templates, results):
                        img = draw_contour(img, t, r.T_camera_body, draw_cam, confidence_color(r.confidence))
                    if args.show_confidence:
                        img = label(img, "  ".join(f"{b.name} {r.confidence:.2f}{' LOST' if r.lost else ''}"
                                                   for b, r in zip(bodies, results)))
                    video.write(img)
                n += 1
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(fps=f"{n / max(t_track, 1e-9):.0f}")
            if n == 0:
                raise InputError(f"{source.name} gave no frames")
            log.flush()
        if video is not None:
            video.close()
    except BaseException:
        if video is not None:
            video.abort()
        raise
    finally:
        if bar is not None:
            bar.close()
    print(f"tracked {n} frames of {source.name}: {1000 * t_track / max(n, 1):.2f} ms/frame; poses in "
          f"{log_path}" + (f", overlay {args.overlay}" if args.overlay else ""))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rbot", description="Sparse region-based 6-DoF object tracking on a CPU.")
    parser.add_argument("--version", action="version", version=f"rbot {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_precompute(sub)
    _add_render_sequence(sub)
    _add_evaluate(sub)
    _add_demo(sub)
    _add_track(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except RbotError as exc:
        print(f"rbot {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # disk full, permissions changed during the run, ...: no traceback, outputs intact
        print(f"rbot {args.command}: error: {exc.strerror or exc}" + (f": {exc.filename}" if exc.filename else ""),
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
