"""`rbot track`: poses (and an overlay) for a video, an image folder or a live camera."""
from __future__ import annotations

import os
import time
from pathlib import Path

from .common import unique_names


def add_parser(sub):
    p = sub.add_parser("track", help="track bodies through a video, an image folder or a live camera")
    p.add_argument("source", nargs="?", default=None, help="video file or folder of images")
    p.add_argument("--camera-index", type=int, default=None, help="read a live camera instead of a file")
    p.add_argument("--mesh", action="append", required=True, help="mesh file (repeat for several bodies)")
    p.add_argument("--unit", default="m", help="mesh unit: mm, cm, m or metres per unit")
    p.add_argument("--camera", required=True, help="camera file (JSON/YAML: fx fy cx cy width height)")
    p.add_argument("--init-pose", action="append", default=None,
                   help="initial T_camera_body per mesh (JSON, or a text file of 12/16 numbers)")
    p.add_argument("--init-box", default=None, metavar="X,Y,W,H",
                   help="instead of --init-pose (one mesh): the body's box in the first frame, in pixels; rbot "
                        "searches for the pose in it (Tracker.initialize)")
    p.add_argument("--init-distance", type=float, default=None,
                   help="with --init-box: the body's approximate distance from the camera (m)")
    p.add_argument("--detections", default=None, metavar="FILE",
                   help="one body: another system's output as JSON lines {\"frame\": i, \"T_camera_body\": 4x4} or "
                        "{\"frame\": i, \"box\": [x, y, w, h]}, with an optional \"available_at\": j >= i (the frame "
                        "at which it arrives; default i); poses are late corrections, boxes restart the body")
    p.add_argument("--depth", metavar="DIR|FILE", help="depth frame k for frame k (a folder in natural order, or a "
                   "file: one frame): 16-bit PNG/TIFF (--depth-scale), float32 TIFF/.npy in metres; 0/NaN: none")
    p.add_argument("--depth-scale", type=float, metavar="METRES_PER_UNIT", help="metres per unit of 16-bit depth "
                   "(default 0.001: 1 mm as RealSense writes; TUM RGB-D 0.0002; BOP depth_scale / 1000)")
    p.add_argument("--depth-camera", metavar="CAMERA_FILE", help="for depth not registered to the colour image: "
                   "the depth camera's own camera file (with --T-color-depth)")
    p.add_argument("--T-color-depth", metavar="POSE_FILE", help="with --depth-camera: the 4x4 transform of depth-"
                   "camera points into the colour camera (JSON or 12/16 numbers; metres or --pose-unit)")
    p.add_argument("--pose-unit", default="m", help="unit of translations in text pose files")
    p.add_argument("--out", default="rbot_track_out", help="output folder (poses.jsonl)")
    p.add_argument("--overlay", default=None, help="write an overlay video (e.g. out.mp4)")
    p.add_argument("--show-confidence", action="store_true", help="print the confidence on the overlay")
    p.add_argument("--preset", default="srt3d", choices=["srt3d", "icg"])
    p.add_argument("--no-prediction", action="store_true",
                   help="start each frame from the last pose (default: constant-velocity prediction)")
    p.add_argument("--no-recovery", action="store_true",
                   help="do not search for a lost body (default: search around the last good pose)")
    p.add_argument("--plain", action="store_true",
                   help="the preset as published: no prediction, no recovery, absolute confidence, the preset's "
                        "histogram bins (default: rbot's measured best, see docs/results.md)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="any TrackerConfig parameter on top of the above, by section and field, e.g. "
                        "--set lines.n_lines=100 (repeatable; docs/parameters.md)")
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--n-divides", type=int, default=4, help="template views: 10 * 4^n + 2 (cached on disk)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run)


MAX_CORRECTION_FRAMES = 120  # frames kept for late corrections at most (~1 MB each at 640 x 512)


def read_detections(path, intrinsics=None) -> dict:
    """{available_at: [detection, ...]} from a JSON-lines file of {"frame": i, "T_camera_body": 4x4}
    or {"frame": i, "box": [x, y, w, h]} (optional "available_at": j >= i); every line checked: a
    pose as every pose that enters the tracker (rbot.geometry.check_entering_pose), a box as
    Tracker.initialize checks it in the image of `intrinsics` (when given)."""
    import json

    from ..errors import InputError
    from ..geometry import check_entering_pose
    from ..io import _RepeatedKey, _unique_keys, read_text  # the JSON files' repeated-key check
    from ..pose_search import check_box

    out = {}
    for n, line in enumerate(read_text(path, "detections").splitlines(), 1):
        if not line.strip():
            continue
        where = f"{path} line {n}"
        try:
            d = json.loads(line, object_pairs_hook=_unique_keys)
        except json.JSONDecodeError as e:
            raise InputError(f"{where}: not JSON ({e.msg})") from None
        except _RepeatedKey as e:
            raise InputError(f"{where}: \"{e.args[0]}\" is given twice; give each field once") from None
        except (ValueError, RecursionError):  # json's own: an integer of more than 4,300 digits, too deep a nesting
            raise InputError(f"{where}: not a detection (a number of more than 4,300 digits, or lists nested too "
                             "deep)") from None
        if (not isinstance(d, dict) or not isinstance(d.get("frame"), int) or isinstance(d.get("frame"), bool)
                or d["frame"] < 0):
            raise InputError(f"{where}: needs \"frame\": a frame number >= 0")
        at = d.get("available_at", d["frame"])
        if isinstance(at, bool) or not isinstance(at, int) or at < d["frame"]:
            raise InputError(f"{where}: \"available_at\" must be a frame number >= \"frame\" ({d['frame']})")
        if ("T_camera_body" in d) == ("box" in d):
            raise InputError(f"{where}: give either \"T_camera_body\" (4x4, metres) or \"box\" ([x, y, w, h] px)")
        if "T_camera_body" in d:
            det = ("pose", d["frame"], check_entering_pose(d["T_camera_body"], f"{where} T_camera_body",
                                                           "write the file's translations in metres"))
        else:
            b = d["box"]
            if not isinstance(b, list) or len(b) != 4:
                raise InputError(f"{where}: \"box\" must be [x, y, w, h] in pixels")
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in b):
                raise InputError(f"{where}: \"box\" {b} must hold four numbers (x, y, w, h in pixels)")
            box = tuple(float(v) for v in b)
            if intrinsics is not None:
                try:
                    box = check_box(box, intrinsics)
                except InputError as e:
                    raise InputError(f"{where}: {e}") from None
            det = ("box", d["frame"], box)
        out.setdefault(at, []).append(det)
    return out


def _apply_detection(tracker, frame, det, i, results, restart, depth=None):
    """A pose: a late correction of its frame; a box of this frame: a restart in it. restart: the
    stream frame that is the tracker's frame 0; depth: this frame's or None. Returns (results, restart)."""
    import sys

    from ..errors import InputError

    kind, k, value = det
    if kind == "pose":
        c = tracker.correct(value, k - restart) if k >= restart else None
        if c is None or not c.applied:
            why = c.reason if c is not None else f"it is older than the restart at frame {restart}"
            print(f"rbot track: frame {i}: correction for frame {k} not applied: {why}", file=sys.stderr)
            return results, restart
        if c.disagreed:  # applied, but worth knowing: the track and the other system parted ways
            print(f"rbot track: frame {i}: correction for frame {k} applied against a confident track "
                  f"({100 * c.disagreement_m:.1f} cm / {c.disagreement_deg:.1f} deg off it; re-tracked from it, "
                  f"the current frame bears it out)", file=sys.stderr)
        return [tracker.refine(frame, c.T_camera_body, **_depth_kw(tracker.refine, depth))], restart
    if k != i:
        print(f"rbot track: frame {i}: a box for frame {k} arrived late; boxes restart only the frame they are for",
              file=sys.stderr)
        return results, restart
    from ..tracker import Tracker

    search = Tracker(tracker.templates, tracker.intrinsics, tracker.config)  # the running track stays intact
    try:
        r = search.initialize(frame, value)
    except InputError as e:  # e.g. a box cut by the border on both axes: one detection, not the whole run
        print(f"rbot track: frame {i}: the box {value} is not used: {e}; tracking continues", file=sys.stderr)
        return results, restart
    if not r.found:
        print(f"rbot track: frame {i}: no body found in the box {value}; tracking continues", file=sys.stderr)
        return results, restart
    tracker.reset(frame, r.T_camera_body, **_depth_kw(tracker.reset, depth))
    return [tracker.refine(frame, r.T_camera_body, **_depth_kw(tracker.refine, depth))], i


def _parse_box(text):
    """(x, y, w, h) from 'X,Y,W,H' or a list of four numbers."""
    from ..errors import InputError

    try:
        box = tuple(float(v) for v in (text if isinstance(text, list) else str(text).replace(" ", "").split(",")))
    except (TypeError, ValueError):
        box = ()
    if len(box) != 4:
        raise InputError(f"--init-box {text!r}: expected X,Y,W,H in pixels (corner, then size), e.g. 210,140,180,160")
    return box


def _initialize(tracker, frame, box, distance):
    """The first pose from the box; a clear error when nothing is found, a warning when ambiguous."""
    import sys

    from ..errors import InputError

    r = tracker.initialize(frame, box, distance)
    if not r.found:
        raise InputError(f"no body found in --init-box {box} of the first frame (best contrast "
                         f"{r.box_confidence * r.box_separability:.2f} under the box's colours); check the box "
                         "(x, y, w, h in pixels of the first frame), give --init-distance, or --init-pose")
    if r.ambiguous:
        print(f"rbot track: warning: the box leaves {1 + len(r.alternatives)} poses nearly equally likely (confidence "
              + ", ".join(f"{c.confidence:.2f}" for c in [r.candidates[0]] + r.alternatives)
              + "); tracking the first; give --init-pose if it is the wrong one", file=sys.stderr)
    return r.T_camera_body


def _check_depth_options(args) -> None:
    """The depth options among themselves, before any file is opened."""
    import math

    from ..errors import InputError

    if args.depth is None:
        for opt, val in (("--depth-scale", args.depth_scale), ("--depth-camera", args.depth_camera),
                         ("--T-color-depth", args.T_color_depth)):
            if val is not None:
                raise InputError(f"{opt} goes with --depth DIR|FILE (the depth frames)")
        return
    if args.camera_index is not None:
        raise InputError("--depth reads depth files paired with a video or an image folder, not a --camera-index")
    if args.depth_scale is not None and not (math.isfinite(args.depth_scale) and args.depth_scale > 0):
        raise InputError(f"--depth-scale is metres per unit of the 16-bit depth images (> 0, e.g. 0.001 for "
                         f"millimetres), got {args.depth_scale}")
    if (args.depth_camera is None) != (args.T_color_depth is None):
        raise InputError("give --depth-camera CAMERA_FILE and --T-color-depth POSE_FILE together (a depth camera "
                         "with its own intrinsics and pose), or neither (depth registered to the colour image)")


def _depth_frames(args, cam, n_frames: int, exact: bool):
    """None without --depth; else rbot.depth_image.DepthFrames of --depth (registered from --depth-camera
    when given), the count against the n_frames to track (exact: an image folder's; a video
    container's may be off by a few frames) and the first depth frame checked before any work."""
    from ..depth_image import DepthFrames, DepthSource, read_transform_file
    from ..errors import InputError
    from ..io import read_camera_file

    if args.depth is None:
        return None
    source = DepthSource(args.depth, args.depth_scale)
    if n_frames and len(source) < (n_frames if exact or n_frames == 1 else 0.9 * n_frames - 1):
        raise InputError(f"--depth {args.depth} has {len(source)} depth frames for the {n_frames} frames to track: "
                         "give one depth frame per frame (or --max-frames)")
    depths = DepthFrames(source, cam, read_camera_file(args.depth_camera) if args.depth_camera else None,
                         read_transform_file(args.T_color_depth, args.pose_unit) if args.T_color_depth else None,
                         units_fix="give --depth-scale METRES_PER_UNIT for 16-bit images (0.001 for millimetres); "
                                   "float files hold metres", undistorted=False)  # Tracker.prepare_depth undistorts
    depths[0]  # read and checked now
    return depths


def _depth_kw(method, depth) -> dict:
    """{"depth": depth} when there is depth and the tracker's method takes it, else {}."""
    import inspect

    return {"depth": depth} if depth is not None and "depth" in inspect.signature(method).parameters else {}


def run(args) -> int:
    import json
    import sys

    from ..body import Body
    from ..config import PRESETS, TRACK_DEFAULTS
    from ..depth_image import LOW_COVERAGE, depth_coverage
    from ..errors import InputError
    from ..frames import FrameSource
    from ..io import read_camera_file, read_pose_file
    from ..multi import MultiTracker
    from ..overlay import VideoWriter, confidence_color, draw_contour, label
    from ..safefile import atomic_path, check_output_dir, check_output_file
    from ..template_cache import cached_templates
    from ..templates import TemplateConfig
    from ..tracker import Tracker
    from .evaluate import parse_settings

    # 1. every argument and path, before any work
    box = None
    if args.init_box is not None:
        if args.init_pose:
            raise InputError("give either --init-pose or --init-box, not both")
        if len(args.mesh) != 1:
            raise InputError("--init-box starts one body: give one --mesh (several bodies need --init-pose)")
        box = _parse_box(args.init_box)
    elif not args.init_pose:
        raise InputError("give the first frame's pose (--init-pose FILE) or the body's box in it (--init-box X,Y,W,H)")
    elif len(args.mesh) != len(args.init_pose):
        raise InputError(f"got {len(args.mesh)} --mesh and {len(args.init_pose)} --init-pose: give one pose per mesh")
    if args.init_distance is not None and (box is None or not args.init_distance > 0):
        raise InputError("--init-distance is the body's distance (m, > 0) for --init-box")
    detections = {}
    if args.detections is not None:
        if len(args.mesh) != 1:
            raise InputError("--detections feeds one body: give one --mesh")
    if args.source is None and args.camera_index is None:
        raise InputError("give a video file or image folder, or --camera-index N")
    if args.source is not None and args.camera_index is not None:
        raise InputError("give either a video file / image folder or --camera-index, not both")
    if args.max_frames is not None and args.max_frames < 1:
        raise InputError(f"--max-frames must be >= 1, got {args.max_frames}")
    settings = parse_settings(args.set)
    _check_depth_options(args)
    if args.source is not None and not Path(args.source).exists():
        raise InputError(f"no such video file or image folder: {args.source}")
    inputs = [args.source, args.camera, *args.mesh, *(args.init_pose or []), args.detections,
              args.depth, args.depth_camera, args.T_color_depth]
    out = check_output_dir(args.out, inputs=inputs, what="--out folder")  # refuses the input image folder too
    log_path = check_output_file(out / "poses.jsonl", inputs=inputs, what="pose log")
    if args.overlay:
        overlay = check_output_file(args.overlay, inputs=inputs + [log_path], what="--overlay video")
        if overlay.suffix.lower() not in (".mp4", ".avi", ".mov", ".mkv"):
            raise InputError(f"--overlay {overlay} needs a video suffix (.mp4, .avi, .mov, .mkv)")
        if overlay.resolve() == log_path.resolve():
            raise InputError("--overlay cannot be the pose log")
    cam = read_camera_file(args.camera)
    if args.detections is not None:  # its boxes checked in the camera's image
        detections = read_detections(args.detections, cam)
    poses = [read_pose_file(p, args.pose_unit) for p in args.init_pose] if box is None else None
    names = unique_names(args.mesh)
    bodies = [Body.from_file(m, args.unit, name=n) for m, n in zip(args.mesh, names)]
    overrides = {} if args.plain else dict(TRACK_DEFAULTS)
    if args.no_prediction:
        overrides["motion.prediction"] = False
    if args.no_recovery:
        overrides["recovery.enabled"] = False
    delays = [at - det[1] for at, dets in detections.items() for det in dets if det[0] == "pose"]
    if delays:  # keep the frames a late correction may need to re-track from (rbot.corrections)
        overrides["corrections.kept_frames"] = min(max(delays) + 1, MAX_CORRECTION_FRAMES)
    cfg = PRESETS[args.preset]({**overrides, **settings})
    tcfg = TemplateConfig(n_divides=args.n_divides)
    source = FrameSource(args.source, args.camera_index)
    n_to_track = min(len(source), args.max_frames or len(source))  # 0: a video that does not say
    depths = _depth_frames(args, cam, n_to_track, exact=args.source is not None and Path(args.source).is_dir())

    # 2. the work: outputs go to temporary files, renamed into place only when the run is complete
    templates = [cached_templates(b, tcfg, progress=not args.quiet) for b in bodies]
    # several bodies: one thread per body's tracker, up to the cores (the poses do not depend on it)
    tracker = (Tracker(templates[0], cam, cfg) if len(bodies) == 1
               else MultiTracker(bodies, templates, cam, cfg, threads=max(1, min(len(bodies), os.cpu_count() or 1))))
    undistort = tracker.prepare_frame if len(bodies) == 1 else tracker.trackers[0].prepare_frame
    draw_cam = cam.pinhole()
    video = None
    bar = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=len(source) or None, desc="track", unit="frame")
    n, warned, past_depth = 0, False, False
    restart = 0  # the stream frame of the tracker's frame 0 (moved by a restart from a detection box)
    t_track = 0.0
    try:
        with atomic_path(log_path) as tmp_log, open(tmp_log, "w") as log:
            for i, frame in enumerate(source):
                if args.max_frames is not None and i >= args.max_frames:
                    break
                if frame.shape[:2] != cam.shape:
                    raise InputError(f"frame {i} of {source.name} is {frame.shape[1]}x{frame.shape[0]} but the "
                                     f"camera file says {cam.width}x{cam.height}")
                depth = depths[i] if depths is not None and i < len(depths.source) else None
                if depths is not None and depth is None and not past_depth:  # a video longer than its count said
                    past_depth = True
                    print(f"rbot track: warning: no depth frame for frame {i} and on ({len(depths.source)} depth "
                          "frames); tracked by colour alone from here", file=sys.stderr)
                if depth is not None and not warned and depth_coverage(depth) < LOW_COVERAGE:
                    warned = True
                    print(f"rbot track: warning: depth frame {i} ({depths.source.files[i]}) has "
                          f"{100 * depth_coverage(depth):.1f} % valid pixels; tracked by colour where depth "
                          "is missing (warned once)", file=sys.stderr)
                t0 = time.perf_counter()
                if len(bodies) == 1:
                    if i == 0 and box is not None:  # find the pose in the box, then refine it like a given one
                        poses = [_initialize(tracker, frame, box, args.init_distance)]
                        results = [tracker.refine(frame, poses[0], **_depth_kw(tracker.refine, depth))]
                    elif i == 0:  # learn the colour model at the given pose, then refine it on the same frame
                        tracker.reset(frame, poses[0], **_depth_kw(tracker.reset, depth))
                        results = [tracker.refine(frame, poses[0], **_depth_kw(tracker.refine, depth))]
                    else:
                        results = [tracker.track(frame, poses[0], **_depth_kw(tracker.track, depth))]
                    for det in detections.get(i, []):  # what another system delivers at this frame
                        results, restart = _apply_detection(tracker, frame, det, i, results, restart, depth)
                else:
                    if i == 0:
                        tracker.reset(frame, poses, **_depth_kw(tracker.reset, depth))
                        results = tracker.refine(frame, poses, **_depth_kw(tracker.refine, depth))
                    else:
                        results = tracker.track(frame, poses, **_depth_kw(tracker.track, depth))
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
    late = sorted((det[1], at) for at, dets in detections.items() if at >= n for det in dets)
    if late:
        import sys

        print(f"rbot track: warning: {len(late)} detections arrive after the last frame tracked ({n - 1}) and were "
              "not applied: " + ", ".join(f"frame {k}" + (f" (arriving at {at})" if at != k else "") for k, at in late),
              file=sys.stderr)
    print(f"tracked {n} frames of {source.name}: {1000 * t_track / max(n, 1):.2f} ms/frame; poses in "
          f"{log_path}" + (f", overlay {args.overlay}" if args.overlay else ""))
    return 0
