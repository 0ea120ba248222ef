"""The online tracker: SRT3D's sparse region-based method (see docs/algorithm.md).

Per frame: for each correspondence iteration i (scale s_i), build correspondence lines from the
closest template view at the current pose, compute each line's contour-location distribution
from the colour histograms, then take n_update_iterations Tikhonov-damped Newton steps on a
body-frame twist.  The histograms are updated once per frame at the final pose.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from .camera import Intrinsics
from .correspondence import (Lines, distributions, line_pixels, min_variance, moments, segment_probabilities,
                             step_function)
from .errors import InputError
from .geometry import check_pose
from .histograms import ColorHistograms
from .motion import ConstantVelocity
from .optimizer import apply_update, local_derivative, newton_step, residuals_and_jacobian


@dataclass(frozen=True)
class TrackerConfig:
    """Every parameter of the tracker; defaults are SRT3D's. Lengths in pixels unless noted.

    n_lines: correspondence lines per body (<= template n_points).
    n_bins: histogram bins per colour channel (2..64, powers of two).
    learning_rate_f / learning_rate_b: per-frame histogram update rates (1 = replace).
    unconsidered_line_length / considered_line_length: histogram pixels skipped next to the contour /
        taken at most per side and line.
    function_length / distribution_length: segments of the step template / contour positions.
    function_amplitude / function_slope: the smoothed step h_f = 1/2 - a tanh(x / (2 s)) (s = 0: sign).
    scales: segment length (px) of correspondence iteration i; later iterations use the last value.
    min_continuous_distance: minimum fg/bg distance of a valid line, in segments.
    n_corr_iterations / n_update_iterations: correspondence searches per frame / Newton steps per search.
    n_global_iterations: of the Newton steps per search, how many use the Gaussian (global) derivative.
    learning_rate: factor of the local (finite-difference) derivative.
    tikhonov_rotation (per rad^2) / tikhonov_translation (per m^2): constant damping of the Newton step.
    standard_deviations: ICG-style per-iteration line standard deviations (px); empty = SRT3D weighting.
    min_valid_lines: fewer valid lines than this -> no update in that iteration; at the end -> lost.
    lost_threshold: TrackResult.lost when confidence < this.
    occlusion_dilation_px: multi-body only: radius around a line centre that must not be covered by a nearer body.
    motion_prediction: start each frame from a constant-velocity prediction (rbot.motion) instead of
        the given pose; the velocity is damped by the last confidence and cleared by reset().
    prediction_gain: fraction of the last inter-frame motion that is predicted.
    recovery: when a frame is lost, search hypotheses around the last good pose (and do not update
        the colour model with a lost pose).
    recovery_max_hypotheses: bound on the hypotheses tried per lost frame (each costs ~3/7 of a frame).
    """

    n_lines: int = 200
    n_bins: int = 32
    learning_rate_f: float = 0.2
    learning_rate_b: float = 0.2
    unconsidered_line_length: float = 1.0
    considered_line_length: float = 18.0
    function_length: int = 8
    distribution_length: int = 12
    function_amplitude: float = 0.36
    function_slope: float = 0.0
    scales: tuple = (5, 2, 2, 1)
    min_continuous_distance: float = 6.0
    n_corr_iterations: int = 7
    n_update_iterations: int = 2
    n_global_iterations: int = 1
    learning_rate: float = 1.3
    tikhonov_rotation: float = 5000.0
    tikhonov_translation: float = 500000.0
    standard_deviations: tuple = ()
    min_valid_lines: int = 10
    lost_threshold: float = 0.5
    occlusion_dilation_px: float = 4.0
    motion_prediction: bool = False
    prediction_gain: float = 1.0
    recovery: bool = False
    recovery_max_hypotheses: int = 12

    def __post_init__(self):
        def need(cond, msg):
            if not cond:
                raise InputError(f"TrackerConfig: {msg}")

        for f in fields(self):
            v = getattr(self, f.name)
            if f.type in ("int", int) or f.name == "recovery_max_hypotheses":
                need(isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)),
                     f"{f.name} must be an integer, got {v!r}")
            elif f.type in ("float", float):
                need(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_)),
                     f"{f.name} must be a number, got {v!r}")
                need(np.isfinite(v), f"{f.name} must be finite, got {v!r}")
            elif f.type in ("bool", bool):
                need(isinstance(v, (bool, np.bool_)), f"{f.name} must be True or False, got {v!r} "
                     "(a string such as 'false' is not a boolean)")
            elif f.type in ("tuple", tuple):
                ok = isinstance(v, (list, tuple, np.ndarray)) and all(
                    isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))
                    and np.isfinite(x) for x in v)
                need(ok, f"{f.name} must be a sequence of numbers, got {v!r}")
        need(1 <= self.n_lines <= 10000, "n_lines must be in 1..10000")
        need(1 <= self.min_valid_lines <= self.n_lines,
             f"min_valid_lines must be in 1..n_lines ({self.n_lines}), got {self.min_valid_lines}")
        need(self.function_length <= 256 and self.distribution_length <= 256,
             "function_length and distribution_length must be <= 256 segments")
        need(self.n_corr_iterations <= 100 and self.n_update_iterations <= 100, "iteration counts must be <= 100")
        need(self.n_bins in (2, 4, 8, 16, 32, 64), f"n_bins must be a power of two in 2..64, got {self.n_bins}")
        for name in ("learning_rate_f", "learning_rate_b"):
            need(0.0 < getattr(self, name) <= 1.0, f"{name} must be in (0, 1]")
        need(0 <= self.unconsidered_line_length <= 100, "unconsidered_line_length must be in 0..100 px")
        need(1 <= self.considered_line_length <= 1000, "considered_line_length must be in 1..1000 px "
             f"(SRT3D uses 18), got {self.considered_line_length}")
        need(self.function_length >= 2 and self.function_length % 2 == 0, "function_length must be even and >= 2")
        need(self.distribution_length >= 2, "distribution_length must be >= 2")
        need(0.0 < self.function_amplitude < 0.5, "function_amplitude must be in (0, 0.5)")
        need(self.function_slope >= 0.0, "function_slope must be >= 0")
        need(all(int(x) == x for x in self.scales), f"scales must be integers, got {self.scales!r}")
        object.__setattr__(self, "scales", tuple(int(s) for s in self.scales))
        need(len(self.scales) >= 1 and all(1 <= s <= 64 for s in self.scales), "scales must be integers in 1..64")
        object.__setattr__(self, "standard_deviations", tuple(float(s) for s in self.standard_deviations))
        need(all(s > 0 for s in self.standard_deviations), "standard_deviations must be positive")
        need(self.min_continuous_distance >= 0, "min_continuous_distance must be >= 0")
        need(self.n_corr_iterations >= 1 and self.n_update_iterations >= 1, "iteration counts must be >= 1")
        need(0 <= self.n_global_iterations <= self.n_update_iterations,
             "n_global_iterations must be in 0..n_update_iterations")
        need(self.learning_rate >= 0, "learning_rate must be >= 0")
        need(self.tikhonov_rotation >= 0 and self.tikhonov_translation >= 0, "Tikhonov parameters must be >= 0")
        need(0.0 <= self.lost_threshold <= 1.0, "lost_threshold must be in [0, 1]")
        need(self.occlusion_dilation_px >= 0, "occlusion_dilation_px must be >= 0")
        need(0.0 <= self.prediction_gain <= 2.0, "prediction_gain must be in [0, 2]")
        need(isinstance(self.recovery_max_hypotheses, (int, np.integer)) and self.recovery_max_hypotheses >= 1,
             "recovery_max_hypotheses must be an integer >= 1")

    @property
    def n_segments(self) -> int:
        return self.function_length + self.distribution_length - 1

    def scale(self, i: int) -> int:
        return self.scales[i] if i < len(self.scales) else self.scales[-1]

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "TrackerConfig":
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise InputError(f"unknown TrackerConfig fields {sorted(unknown)}")
        return cls(**d)

    @classmethod
    def srt3d(cls, **overrides) -> "TrackerConfig":
        """SRT3D's defaults (the same as TrackerConfig())."""
        return cls(**overrides)

    @classmethod
    def icg(cls, **overrides) -> "TrackerConfig":
        """ICG/M3T's region modality: per-iteration standard deviations 15, 5, 3.5, 1.5 px."""
        base = dict(scales=(6, 4, 2, 1), standard_deviations=(15.0, 5.0, 3.5, 1.5), n_bins=16,
                    function_amplitude=0.43, function_slope=0.5, min_continuous_distance=3.0,
                    unconsidered_line_length=0.5, considered_line_length=20.0, n_corr_iterations=5,
                    tikhonov_rotation=1000.0, tikhonov_translation=30000.0)
        base.update(overrides)
        return cls(**base)


PRESETS = {"srt3d": TrackerConfig.srt3d, "icg": TrackerConfig.icg}


@dataclass
class TrackResult:
    """T_camera_body: refined 4x4 pose (the input pose when lost for lack of lines);
    n_valid_lines at the final pose; confidence in [0, 1] (mean inside/outside contrast of the
    line segment probabilities at the final pose, see docs); lost = confidence < lost_threshold
    or too few valid lines; n_iterations: Newton steps taken; recovered: the pose comes from the
    recovery search (TrackerConfig.recovery) after the normal iterations lost the body."""

    T_camera_body: np.ndarray
    n_valid_lines: int
    confidence: float
    lost: bool
    n_iterations: int
    view: int = -1
    timings_ms: dict = field(default_factory=dict, repr=False)
    recovered: bool = False


def check_frame(frame, intrinsics: Intrinsics) -> np.ndarray:
    """Validate an (H, W, 3) uint8 RGB frame of the intrinsics' size; returns it unchanged."""
    if not isinstance(frame, np.ndarray):
        raise InputError(f"frame must be a numpy array (H, W, 3) uint8 RGB, got {type(frame).__name__}")
    if frame.dtype != np.uint8:
        raise InputError(f"frame must be uint8 RGB, got dtype {frame.dtype}; convert with "
                         "(np.clip(img, 0, 1) * 255).astype(np.uint8) for floats in [0, 1]")
    if frame.ndim == 2:
        raise InputError("frame is greyscale (H, W); rbot needs colour (H, W, 3) RGB, e.g. np.dstack([g, g, g])")
    if frame.ndim != 3 or frame.shape[2] != 3:
        hint = " (RGBA: drop alpha with frame[..., :3])" if frame.ndim == 3 and frame.shape[2] == 4 else ""
        raise InputError(f"frame must have shape (H, W, 3), got {frame.shape}{hint}")
    if frame.shape[:2] != intrinsics.shape:
        raise InputError(f"frame is {frame.shape[1]}x{frame.shape[0]} but the intrinsics are "
                         f"{intrinsics.width}x{intrinsics.height}; resize the frame or use Intrinsics.scaled()")
    return frame


class _Projection:
    """Closest view at a pose and its first n_lines points projected into the image."""

    __slots__ = ("view", "points", "Xc", "z", "center", "normal", "d_f", "d_b", "ok")

    def __init__(self, templates, T, n_lines, cam: Intrinsics, view=None):
        self.view = templates.closest_view(T) if view is None else view
        R, t = T[:3, :3], T[:3, 3]
        self.points = templates.centers64[self.view, :n_lines]
        self.Xc = self.points @ R.T + t
        self.z = self.Xc[:, 2]
        ok = self.z > 1e-3
        z = np.where(ok, self.z, 1.0)
        self.center = np.column_stack([cam.fx * self.Xc[:, 0] / z + cam.cx, cam.fy * self.Xc[:, 1] / z + cam.cy])
        n = templates.normals64[self.view, :n_lines] @ R.T
        n2 = n[:, :2]
        norm = np.sqrt((n2 * n2).sum(axis=1))
        ok &= norm > 1e-6
        self.normal = n2 / np.where(norm > 1e-6, norm, 1.0)[:, None]
        self.d_f = templates.fg_distances64[self.view, :n_lines]
        self.d_b = templates.bg_distances64[self.view, :n_lines]
        self.ok = ok


class Tracker:
    """Tracks one body: `track(frame, T_camera_body) -> TrackResult`.

    templates: rbot.Templates of the body; intrinsics: the camera; config: TrackerConfig.
    State: only the colour histograms, initialised from the first frame (or by reset(frame, pose)).
    """

    def __init__(self, templates, intrinsics: Intrinsics, config: TrackerConfig = TrackerConfig(),
                 backend: str = "auto"):
        """backend: 'numba' (compiled hot loops), 'numpy' (pure numpy), or 'auto' (numba if installed)."""
        from .templates import Templates

        self.backend = _resolve_backend(backend)
        if not isinstance(templates, Templates):
            raise InputError(f"Tracker needs rbot.Templates as its first argument, got {type(templates).__name__}; "
                             "use Tracker.from_mesh(mesh_file, intrinsics, unit_in_metres) to build them from a mesh")
        if isinstance(config, dict):
            config = TrackerConfig.from_dict(config)
        if not isinstance(config, TrackerConfig):
            raise InputError(f"config must be a TrackerConfig, got {type(config).__name__}")
        if not isinstance(intrinsics, Intrinsics):
            raise InputError(f"intrinsics must be an rbot.Intrinsics, got {type(intrinsics).__name__}")
        self._undistort = None
        if intrinsics.has_distortion:
            from .undistort import Undistorter

            self._undistort = Undistorter(intrinsics)
        if config.n_lines > templates.n_points:
            raise InputError(f"config.n_lines={config.n_lines} exceeds the {templates.n_points} points per view "
                             "of the templates; lower n_lines or precompute with more points")
        self.templates = templates
        self.intrinsics = intrinsics
        self.config = config
        self.histograms = ColorHistograms(config.n_bins)
        self._h_f = step_function(config.function_length, config.function_amplitude, config.function_slope)
        self._var_min = min_variance(config.function_amplitude, config.function_slope)
        self._scales = np.asarray(config.scales, dtype=np.int64)
        self._sds = np.asarray(config.standard_deviations, dtype=np.float64)
        self.occlusion = None  # callable(center (M,2), Xc (M,3)) -> keep mask, set by MultiTracker
        self.profile = False  # True: TrackResult.timings_ms gets per-stage times (benchmarks)
        self.stage_ms: dict = {}
        self.motion = ConstantVelocity(config.prediction_gain)
        self._last_good = None

    def _tic(self) -> float:
        return time.perf_counter() if self.profile else 0.0

    def _toc(self, stage: str, t0: float) -> None:
        if self.profile:
            self.stage_ms[stage] = self.stage_ms.get(stage, 0.0) + (time.perf_counter() - t0) * 1000.0

    # ------------------------------------------------------------------ construction helpers
    @classmethod
    def from_mesh(cls, mesh, intrinsics: Intrinsics, unit_in_metres=1.0, config: TrackerConfig = TrackerConfig(),
                  template_config=None, cache=True, T_body_mesh=None, progress: bool = False) -> "Tracker":
        """Build a tracker from a mesh file (or an rbot.Body), loading cached templates when they
        match (cache=True: ~/.cache/rbot or $RBOT_CACHE; a path: that file; False: no cache)."""
        import trimesh

        from .body import Body
        from .templates import TemplateConfig, cached_templates, load_or_generate

        if isinstance(mesh, Body):
            body = mesh
        elif isinstance(mesh, trimesh.Trimesh):
            body = Body.from_trimesh(mesh, unit_in_metres, T_body_mesh)
        elif isinstance(mesh, (str, bytes)) or hasattr(mesh, "__fspath__"):
            body = Body.from_file(mesh, unit_in_metres, T_body_mesh)
        else:
            raise InputError(f"mesh must be a mesh file path, a trimesh.Trimesh or an rbot.Body, got "
                             f"{type(mesh).__name__}")
        if template_config is None:
            tcfg = TemplateConfig()
        elif isinstance(template_config, dict):
            tcfg = TemplateConfig.from_dict(template_config)
        elif isinstance(template_config, TemplateConfig):
            tcfg = template_config
        else:
            raise InputError(f"template_config must be a TemplateConfig or a dict of its fields, got "
                             f"{type(template_config).__name__}")
        if cache is True:
            t = cached_templates(body, tcfg, progress=progress)
        elif cache is False or cache is None:
            t = load_or_generate(body, tcfg, None, progress=progress)
        else:
            t = load_or_generate(body, tcfg, cache, progress=progress)  # the user's file: never overwritten
        tracker = cls(t, intrinsics, config)
        tracker.body = body
        return tracker

    # ------------------------------------------------------------------ public API
    def reset(self, frame=None, T_camera_body=None, _prepared: bool = False) -> None:
        """Forget the colour model, the velocity and the last good pose; with a frame and pose,
        re-initialise the colour model from them."""
        if frame is None and T_camera_body is not None:
            raise InputError("reset(None, T_camera_body): the colour model is learnt from a frame at that pose; "
                             "pass reset(frame, T_camera_body), or reset() to forget everything")
        if frame is not None:
            if T_camera_body is None:
                raise InputError("reset(frame, T_camera_body) needs the pose together with the frame")
            frame = frame if _prepared else self.prepare_frame(frame)
            T = check_pose(T_camera_body)  # validated before anything is forgotten
        self.histograms.reset()
        self.motion.reset()
        self._last_good = None
        if frame is not None:
            if T[2, 3] > 0:
                self._update_histograms(frame, T)
                self._last_good = T
                if self.config.motion_prediction:
                    self.motion.update(T, 1.0)

    def track(self, frame, T_camera_body) -> TrackResult:
        """Refine T_camera_body (4x4, the pose predicted for this frame) on `frame` ((H, W, 3) uint8 RGB)."""
        frame = self.prepare_frame(frame)
        T_given = check_pose(T_camera_body)
        cfg = self.config
        self.stage_ms = {}
        T0 = self.motion.predict(T_given) if cfg.motion_prediction else T_given
        early = self._begin(frame, T0)
        if early is not None:
            early.T_camera_body = T_given
            self._after(early)
            return early
        if self.backend == "numba" and self.occlusion is None and not self.profile:
            T, n_iter = self._iterate_compiled(frame, T0, cfg.n_corr_iterations)
        else:
            T, n_iter = self._iterate(frame, T0, range(cfg.n_corr_iterations))
        res, T_final = self._evaluate(frame, T_given, T, n_iter)
        if cfg.recovery and res.lost and self._last_good is not None:
            t0 = self._tic()
            res, T_final = self._recover(frame, T_given, res, T_final)
            self._toc("recovery", t0)
        if T_final is not None and not (cfg.recovery and res.lost):
            t0 = self._tic()
            self._update_histograms(frame, T_final)
            self._toc("colour_model", t0)
        res.timings_ms = dict(self.stage_ms)
        self._after(res)
        return res

    def prepare_frame(self, frame) -> np.ndarray:
        """Validate a raw frame and undistort it when the intrinsics carry distortion."""
        check_frame(frame, self.intrinsics)
        return frame if self._undistort is None else self._undistort(frame)

    def _after(self, res):
        if self.config.motion_prediction:
            # full velocity from halfway between the lost threshold and 1, none when lost
            thr = self.config.lost_threshold
            quality = 0.0 if res.lost else float(np.clip(2.0 * (res.confidence - thr) / max(1.0 - thr, 1e-6), 0, 1))
            self.motion.update(res.T_camera_body, quality)
        if not res.lost:
            self._last_good = res.T_camera_body.copy()  # the caller owns the returned array

    def _iterate_compiled(self, frame, T, n_corr):
        """The same iterations as _iterate, in one compiled call (single body, no profiling)."""
        cfg = self.config
        cam = self.intrinsics
        t = self.templates
        h = self.histograms
        T, n = _kernels.track_iterations(
            frame, h.posterior_f, h.shift, h.n_bins, t.centers64, t.normals64, t.fg_distances64, t.bg_distances64,
            t.orientations, np.ascontiguousarray(T), cam.fx, cam.fy, cam.cx, cam.cy, cfg.n_lines, self._scales, n_corr,
            cfg.n_segments, self._h_f, cfg.distribution_length, self._var_min, cfg.min_continuous_distance,
            self._sds, cfg.n_update_iterations, cfg.n_global_iterations, cfg.learning_rate, cfg.tikhonov_rotation,
            cfg.tikhonov_translation, cfg.min_valid_lines)
        return T, int(n)

    def _iterate(self, frame, T, iterations):
        n_iter = 0
        for i in iterations:
            T, n = self._correspondence_iteration(frame, T, i)
            n_iter += n
        return T, n_iter

    def _hypotheses(self, T_good):
        """Starting poses around the last good pose: +-30 deg about the line of sight and about the two
        image axes (through the body centre), lateral shifts of 1.5x the reach of the coarsest
        correspondence lines, and +-12 % depth."""
        from .geometry import exp_so3

        t = T_good[:3, 3]
        z = t / np.linalg.norm(t)
        x = np.cross([0.0, 1.0, 0.0], z)
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        cfg = self.config
        reach_px = 0.5 * cfg.n_segments * max(cfg.scales)
        a = 1.5 * reach_px * float(np.linalg.norm(t)) / self.intrinsics.fx
        out = []
        for axis, ang in ((z, 30), (z, -30), (x, 30), (x, -30), (y, 30), (y, -30)):
            T = T_good.copy()
            T[:3, :3] = exp_so3(axis * np.radians(ang)) @ T_good[:3, :3]
            out.append(T)
        for shift in (a * x, -a * x, a * y, -a * y, 0.12 * t, -0.12 * t):
            T = T_good.copy()
            T[:3, 3] = t + shift
            out.append(T)
        order = [0, 6, 2, 8, 1, 7, 3, 9, 4, 10, 5, 11]  # interleave rotations and shifts
        return [out[k] for k in order][: self.config.recovery_max_hypotheses]

    def _recover(self, frame, T_given, res, T_res):
        """Refine each hypothesis with the three coarse correspondence iterations, keep the most
        confident, finish it with the fine ones; accept it only if it is no longer lost."""
        cfg = self.config
        coarse = range(min(3, cfg.n_corr_iterations))
        best_T, best_conf = None, res.confidence
        for T_h in self._hypotheses(self._last_good):
            T, _ = self._iterate(frame, T_h, coarse)
            r, _ = self._evaluate(frame, T_given, T, 0)
            if r.confidence > best_conf and r.n_valid_lines >= cfg.min_valid_lines:
                best_T, best_conf = T, r.confidence
        if best_T is None:
            return res, T_res
        T, n = self._iterate(frame, best_T, range(len(coarse), cfg.n_corr_iterations))
        r, p = self._evaluate(frame, T_given, T, res.n_iterations + n)
        # accept only a pose that is no longer lost (measured: accepting near-threshold poses
        # and refreshing the colour model there lowered the no-reset success from 56 % to 50 %)
        if p is None or r.lost or r.confidence <= res.confidence:
            return res, T_res
        r.recovered = True
        return r, p

    def _begin(self, frame, T0):
        """Initialise the colour model if needed; a TrackResult if tracking cannot start."""
        if T0[2, 3] <= 0:
            return TrackResult(T0, 0, 0.0, True, 0)
        if not self.histograms.initialized:
            self._update_histograms(frame, T0)
            if not self.histograms.initialized:
                return TrackResult(T0, 0, 0.0, True, 0)
        return None

    def _evaluate(self, frame, T0, T, n_iter):
        """(TrackResult, final pose or None) with confidence and line count at the final pose; the
        result carries T0, lost=True and None when too few lines remain."""
        t0 = self._tic()
        T = T.copy()
        R = T[:3, :3]
        T[:3, :3] = 1.5 * R - 0.5 * R @ R.T @ R  # one polar Newton step removes the round-off drift
        view = self.templates.closest_view(T)
        lines = self._lines(frame, T, 1, view)
        n_valid = 0 if lines is None else len(lines)
        if n_valid < self.config.min_valid_lines:
            self._toc("confidence", t0)
            return TrackResult(T0, n_valid, 0.0, True, n_iter, view), None
        confidence = self._confidence(lines)
        self._toc("confidence", t0)
        return TrackResult(T, n_valid, confidence, confidence < self.config.lost_threshold, n_iter, view), T

    def _finish(self, frame, T0, T, n_iter) -> TrackResult:
        """_evaluate, then the once-per-frame histogram update (used by MultiTracker)."""
        res, T_final = self._evaluate(frame, T0, T, n_iter)
        if T_final is not None:
            t0 = self._tic()
            self._update_histograms(frame, T_final)
            self._toc("colour_model", t0)
        res.timings_ms = dict(self.stage_ms)
        return res

    # ------------------------------------------------------------------ the method
    def _correspondence_iteration(self, frame, T, i):
        cfg = self.config
        scale = cfg.scale(i)
        t0 = self._tic()
        lines = self._lines(frame, T, scale)
        self._toc("lines", t0)
        if lines is None or len(lines) < cfg.min_valid_lines:
            return T, 0
        t0 = self._tic()
        T, n = self._optimise(lines, T, i)
        self._toc("optimisation", t0)
        return T, n

    def _optimise(self, lines, T, i):
        """The n_update_iterations Newton steps of correspondence iteration i."""
        cfg = self.config
        cam = self.intrinsics
        if cfg.standard_deviations:
            sd = cfg.standard_deviations[min(i, len(cfg.standard_deviations) - 1)]
            weight = self._var_min / (lines.k**2 * sd * sd)
        else:
            weight = np.ones(len(lines))
        if self.backend == "numba":
            idx = np.arange(len(lines))
            return _kernels.newton_updates(
                T, lines.points_body, idx, lines.center, lines.normal, lines.k, lines.delta_r, lines.mean,
                lines.variance, lines.prob, len(lines), weight, cam.fx, cam.fy, cam.cx, cam.cy,
                cfg.n_update_iterations, cfg.n_global_iterations, cfg.learning_rate, cfg.tikhonov_rotation,
                cfg.tikhonov_translation, cfg.min_valid_lines)
        n = 0
        for j in range(cfg.n_update_iterations):
            delta, J = residuals_and_jacobian(lines, T, cam.fx, cam.fy, cam.cx, cam.cy)
            if j < cfg.n_global_iterations:
                dl = (lines.mean - delta) / lines.variance
                keep = np.ones(len(delta), dtype=bool)
            else:
                dl, keep = local_derivative(lines, delta, cfg.learning_rate)
            if keep.sum() < cfg.min_valid_lines:
                continue
            w_h = np.where(keep, weight / lines.variance, 0.0)
            g = J.T @ (weight * dl)
            H = -(J.T * w_h) @ J
            theta = newton_step(g, H, cfg.tikhonov_rotation, cfg.tikhonov_translation)
            if theta is None:
                continue
            T_new = apply_update(T, theta)
            if not np.all(np.isfinite(T_new)) or T_new[2, 3] <= 0:
                continue
            T = T_new
            n += 1
        return T, n

    def _lines(self, frame, T, scale, view=None):
        """Valid correspondence lines at pose T and the given scale, or None (view: the closest
        template view at T when the caller has it)."""
        cfg = self.config
        cam = self.intrinsics
        if self.backend == "numba" and self.occlusion is None:
            if view is None:
                view = self.templates.closest_view(T)
            return self._lines_numba(frame, T, scale, view, self._all_true(cfg.n_lines))
        proj = _Projection(self.templates, T, cfg.n_lines, cam, view)
        ok = proj.ok.copy()
        z = np.where(ok, proj.z, 1.0)
        ok &= np.minimum(proj.d_f, proj.d_b) * cam.fx / (z * scale) >= cfg.min_continuous_distance
        c = proj.center
        W, H = cam.width, cam.height
        cu, cv = np.floor(c[:, 0] + 0.5), np.floor(c[:, 1] + 0.5)
        ok &= (cu >= 0) & (cu < W) & (cv >= 0) & (cv < H)
        if self.occlusion is not None and ok.any():
            sel = np.flatnonzero(ok)
            ok[sel] &= self.occlusion(c[sel], proj.Xc[sel])
        if self.backend == "numba":
            return self._lines_numba(frame, T, scale, proj.view, ok)
        sel = np.flatnonzero(ok)
        if len(sel) == 0:
            return None
        nseg = cfg.n_segments
        u, v, k, delta_r = line_pixels(c[sel], proj.normal[sel], scale, nseg)
        inside = ((u.min(axis=1) >= 0) & (u.max(axis=1) < W) & (v.min(axis=1) >= 0) & (v.max(axis=1) < H))
        if not inside.all():
            sel, u, v, k, delta_r = sel[inside], u[inside], v[inside], k[inside], delta_r[inside]
            if len(sel) == 0:
                return None
        pix = frame[v, u]
        pf = self.histograms.posterior_f[self.histograms.bin_index(pix)]
        np.clip(pf, 1e-4, 1.0 - 1e-4, out=pf)
        seg_f = segment_probabilities(pf, scale, nseg)
        logp = distributions(seg_f, self._h_f, cfg.distribution_length)
        mean, var = moments(logp, self._var_min)
        return Lines(points_body=proj.points[sel], center=c[sel], normal=proj.normal[sel], k=k, delta_r=delta_r,
                     mean=mean, variance=var, prob=np.exp(logp), seg_f=seg_f, scale=scale)

    def _all_true(self, n):
        if getattr(self, "_true", None) is None or len(self._true) != n:
            self._true = np.ones(n, dtype=bool)
        return self._true

    def _lines_numba(self, frame, T, scale, view, keep):
        """The same lines as the numpy path of _lines, from the compiled kernel (keep: (n_lines,) bool
        of lines allowed before the kernel's own checks)."""
        cfg = self.config
        cam = self.intrinsics
        M = cfg.n_lines
        t = self.templates
        points = t.centers64[view, :M]
        D, nseg = cfg.distribution_length, cfg.n_segments
        buf = (np.empty(M, np.int64), np.empty((M, 2)), np.empty((M, 2)), np.empty(M), np.empty(M),
               np.empty(M), np.empty(M), np.empty((M, D)), np.empty((M, nseg)), np.empty((M, 3)))
        h = self.histograms
        count = _kernels.build_lines(
            frame, h.posterior_f, h.shift, h.n_bins, points, t.normals64[view, :M], t.fg_distances64[view, :M],
            t.bg_distances64[view, :M], T[:3, :3], T[:3, 3], cam.fx, cam.fy, cam.cx, cam.cy, scale, nseg,
            self._h_f, D, self._var_min, cfg.min_continuous_distance, keep, *buf)
        if count == 0:
            return None
        idx, c, n, k, dr, mean, var, prob, segf, _ = (b[:count] for b in buf)
        return Lines(points_body=points[idx], center=c, normal=n, k=k, delta_r=dr, mean=mean, variance=var,
                     prob=prob, seg_f=segf, scale=scale)

    def _confidence(self, lines: Lines) -> float:
        """Mean over lines of (foreground probability of the 6 segments inside the contour minus
        that of the 6 segments outside it), clipped to [0, 1]. The lines must have been built at
        the pose being scored: the contour then sits at delta = -k delta_r on each line."""
        if self.backend == "numba":
            return float(min(max(_kernels.contour_contrast(lines.seg_f, lines.k, lines.delta_r, len(lines)), 0.0), 1.0))
        delta = -lines.k * lines.delta_r
        nseg = lines.seg_f.shape[1]
        pos = np.floor(delta + nseg / 2.0 + 0.5).astype(np.intp)  # first segment outside the contour
        offs = np.arange(1, 7)
        inner = np.clip(pos[:, None] - offs, 0, nseg - 1)
        outer = np.clip(pos[:, None] + offs - 1, 0, nseg - 1)
        rows = np.arange(len(delta))[:, None]
        contrast = lines.seg_f[rows, inner].mean(axis=1) - lines.seg_f[rows, outer].mean(axis=1)
        return float(np.clip(contrast.mean(), 0.0, 1.0))

    def _update_histograms(self, frame, T) -> bool:
        """Sample fg / bg pixels along the contour normals of the closest view at pose T and
        update the colour model (rate 1 when it is not initialised yet)."""
        cfg = self.config
        cam = self.intrinsics
        lu, lc = cfg.unconsidered_line_length, cfg.considered_line_length
        h = self.histograms
        first = h.initialized
        rate_f = cfg.learning_rate_f if first else 1.0
        rate_b = cfg.learning_rate_b if first else 1.0
        view = self.templates.closest_view(T)
        if self.backend == "numba":
            t, M = self.templates, cfg.n_lines
            size = h.n_bins**3
            if getattr(self, "_counts", None) is None or len(self._counts[0]) != size:
                self._counts = (np.zeros(size), np.zeros(size), np.zeros(size, np.int64))  # kept all-zero
            counts_f, counts_b, touched = self._counts
            n_touched = _kernels.histogram_counts(
                frame, h.shift, h.n_bins, t.centers64[view, :M], t.normals64[view, :M], t.fg_distances64[view, :M],
                t.bg_distances64[view, :M], T[:3, :3], T[:3, 3], cam.fx, cam.fy, cam.cx, cam.cy, lu, lc,
                counts_f, counts_b, touched)
            if first and rate_f == rate_b:
                ok, h.scale = _kernels.update_histograms_sparse(h.raw_fg, h.raw_bg, h.posterior_f, counts_f, counts_b,
                                                                touched, n_touched, rate_f, h.scale)
                return bool(ok)
            h.materialise()
            ok = _kernels.update_histograms(h.raw_fg, h.raw_bg, h.posterior_f, counts_f, counts_b, rate_f, rate_b,
                                            not first)
            counts_f[touched[:n_touched]] = 0.0
            counts_b[touched[:n_touched]] = 0.0
            if ok:
                h.initialized = True
            return bool(ok)
        proj = _Projection(self.templates, T, cfg.n_lines, cam, view)
        ok = proj.ok
        if not ok.any():
            return False
        c, n = proj.center[ok], proj.normal[ok]
        fpx = cam.fx / proj.z[ok]
        steps = np.arange(int(np.ceil(lc)))
        out = []
        for d, sign in ((proj.d_f[ok], -1.0), (proj.d_b[ok], 1.0)):
            count = np.floor(np.minimum(np.where(np.isfinite(d), d * fpx, np.inf) - 2 * lu, lc) + 0.5)
            pos = c[:, None, :] + sign * (lu + steps)[None, :, None] * n[:, None, :]
            u = np.floor(pos[..., 0] + 0.5).astype(np.intp)
            v = np.floor(pos[..., 1] + 0.5).astype(np.intp)
            m = (steps[None, :] < count[:, None]) & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
            out.append(frame[v[m], u[m]])
        return h.update(out[0], out[1], rate_f, rate_b)


def numba_available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


_kernels = None  # rbot._kernels, imported on first use of the numba backend (compiles or loads its cache)


def _resolve_backend(backend: str) -> str:
    global _kernels
    if backend == "auto":
        backend = "numba" if numba_available() else "numpy"
    if backend == "numba" and not numba_available():
        raise InputError("backend='numba' needs the numba package (pip install numba); or use backend='numpy'")
    if backend not in ("numba", "numpy"):
        raise InputError(f"backend must be 'auto', 'numba' or 'numpy', got {backend!r}")
    if backend == "numba" and _kernels is None:
        from . import _kernels as kernels

        _kernels = kernels
    return backend


class MultiTracker:
    """Tracks several bodies in the same frames. Each body keeps its own colour model; a line of
    one body is dropped when its centre (or a point occlusion_dilation_px away, 5-point cross) is
    covered by another body nearer the camera, found by ray casting the other bodies' meshes at
    their current poses (embree; no rendering). Motion prediction works per body; the recovery
    search is single-body only (Tracker)."""

    def __init__(self, bodies, templates, intrinsics: Intrinsics, config: TrackerConfig = TrackerConfig()):
        if len(bodies) != len(templates) or not bodies:
            raise InputError(f"MultiTracker needs one templates object per body, got {len(bodies)} bodies and "
                             f"{len(templates)} templates")
        configs = list(config) if isinstance(config, (list, tuple)) else [config] * len(bodies)
        if len(configs) != len(bodies):
            raise InputError(f"MultiTracker got {len(configs)} configs for {len(bodies)} bodies: pass one "
                             "TrackerConfig for all, or a list with one per body")
        self.bodies = list(bodies)
        self.trackers = [Tracker(t, intrinsics, c) for t, c in zip(templates, configs)]
        for b, t in zip(self.bodies, templates):
            if b.mesh_hash != t.mesh_hash:
                raise InputError(f"templates of {t.body_name!r} were made for another mesh than body {b.name!r}")
        self.intrinsics = intrinsics
        self._poses = [None] * len(bodies)
        meshes = [b.merged_mesh() for b in self.bodies]
        self._rays = [m.ray for m in meshes]
        # plane of every triangle (unit normal, offset) for hit distances from intersects_first
        self._planes = [(np.asarray(m.face_normals), np.einsum("ij,ij->i", m.face_normals, m.vertices[m.faces[:, 0]]))
                        for m in meshes]

    @property
    def n_bodies(self) -> int:
        return len(self.trackers)

    def reset(self, frame=None, poses=None, which=None):
        """Reset every body's colour model (or only body `which`), re-initialising from frame and poses."""
        if which is None:
            idx = list(range(self.n_bodies))
        elif isinstance(which, (int, np.integer)) and not isinstance(which, bool) and 0 <= which < self.n_bodies:
            idx = [int(which)]
        else:
            raise InputError(f"which must be a body index in 0..{self.n_bodies - 1} or None, got {which!r}")
        if poses is not None and (not isinstance(poses, (list, tuple)) or len(poses) != self.n_bodies):
            raise InputError(f"reset needs a list of {self.n_bodies} poses (one per body, in the order of the "
                             f"bodies), got {type(poses).__name__} of length {len(poses) if hasattr(poses, '__len__') else '?'}")
        if frame is not None:
            frame = self.trackers[0].prepare_frame(frame)
            if poses is None:
                raise InputError("reset(frame, poses) needs the poses together with the frame")
            for k in idx:
                check_pose(poses[k], f"poses[{k}]")  # all validated before any colour model is forgotten
        for k in idx:
            self.trackers[k].reset(frame, None if poses is None else poses[k], _prepared=True)

    def _occlusion_for(self, b):
        cam = self.intrinsics
        r = self.trackers[b].config.occlusion_dilation_px
        offsets = np.array([[0.0, 0.0], [r, 0.0], [-r, 0.0], [0.0, r], [0.0, -r]])

        tracker = self.trackers[b]

        def keep(center, Xc):
            t0 = tracker._tic()
            m = len(center)
            uv = (center[:, None, :] + offsets[None]).reshape(-1, 2)
            d = np.column_stack([(uv[:, 0] - cam.cx) / cam.fx, (uv[:, 1] - cam.cy) / cam.fy, np.ones(len(uv))])
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            own = np.repeat(np.linalg.norm(Xc, axis=1), len(offsets))
            covered = np.zeros(len(uv), dtype=bool)
            for o, T in enumerate(self._poses):
                if o == b or T is None:
                    continue
                R, t = T[:3, :3], T[:3, 3]
                origin = -R.T @ t  # the camera centre in body o's frame
                dirs = d @ R
                tri = self._rays[o].intersects_first(np.tile(origin, (len(uv), 1)), dirs)
                hit = np.flatnonzero(tri >= 0)
                if len(hit):
                    nrm, off = self._planes[o]
                    nf = nrm[tri[hit]]
                    dist = (off[tri[hit]] - nf @ origin) / np.einsum("ij,ij->i", nf, dirs[hit])  # ray-plane
                    covered[hit[dist < own[hit]]] = True
            out = ~covered.reshape(m, len(offsets)).any(axis=1)
            tracker._toc("occlusion", t0)
            return out

        return keep

    def track(self, frame, poses) -> list:
        """Refine every body's pose; `poses` is a list of 4x4 T_camera_body, one per body."""
        if not isinstance(poses, (list, tuple)) or len(poses) != self.n_bodies:
            raise InputError(f"expected a list of {self.n_bodies} poses, got {type(poses).__name__}"
                             + (f" of length {len(poses)}" if hasattr(poses, "__len__") else ""))
        frame = self.trackers[0].prepare_frame(frame)
        T0 = [check_pose(T, f"poses[{k}]") for k, T in enumerate(poses)]
        start = [tr.motion.predict(T) if tr.config.motion_prediction else T for tr, T in zip(self.trackers, T0)]
        self._poses = list(start)
        for tr in self.trackers:
            tr.stage_ms = {}
        results = [tr._begin(frame, T) for tr, T in zip(self.trackers, start)]
        for k, r in enumerate(results):
            if r is not None:
                r.T_camera_body = T0[k]
        active = [k for k in range(self.n_bodies) if results[k] is None]
        for k, tr in enumerate(self.trackers):
            tr.occlusion = self._occlusion_for(k)
        n_iter = [0] * self.n_bodies
        try:
            for i in range(max(self.trackers[k].config.n_corr_iterations for k in active) if active else 0):
                for k in active:
                    if i < self.trackers[k].config.n_corr_iterations:
                        self._poses[k], n = self.trackers[k]._correspondence_iteration(frame, self._poses[k], i)
                        n_iter[k] += n
            for k in active:
                results[k] = self.trackers[k]._finish(frame, T0[k], self._poses[k], n_iter[k])
        finally:
            for tr in self.trackers:
                tr.occlusion = None
        for tr, r in zip(self.trackers, results):
            tr._after(r)  # motion model and last good pose (recovery is single-body only)
        return results


def track(frame, T_camera_body, mesh=None, intrinsics: Intrinsics | None = None, unit_in_metres=1.0,
          tracker: Tracker | None = None, config: TrackerConfig = TrackerConfig()) -> TrackResult:
    """One-body convenience: refine T_camera_body on frame.

    With tracker=, the call is tracker.track(frame, T_camera_body) (the tracker keeps its colour
    model across frames). With mesh= and intrinsics=, every call is independent: a fresh tracker
    learns its colour model from this frame at T_camera_body, then refines the pose; the same
    arguments always give the same result. Only the templates (immutable) are kept between calls,
    in memory and on disk; clear the memory copy with rbot.tracker.clear_template_memory()."""
    if tracker is None:
        if mesh is None or intrinsics is None:
            raise InputError("rbot.track needs either tracker= or both mesh= and intrinsics=")
        key = (str(mesh), _mtime(mesh), intrinsics.pinhole() if isinstance(intrinsics, Intrinsics) else intrinsics,
               unit_in_metres, config.n_lines if isinstance(config, TrackerConfig) else None)
        proto = _TEMPLATES.get(key)
        if proto is None:
            proto = Tracker.from_mesh(mesh, intrinsics, unit_in_metres, config)
            _TEMPLATES.clear()
            _TEMPLATES[key] = proto
        tracker = Tracker(proto.templates, intrinsics, config)
        tracker.reset(frame, T_camera_body)
    return tracker.track(frame, T_camera_body)


def _mtime(mesh):
    try:
        import os

        return os.stat(mesh).st_mtime_ns
    except (TypeError, OSError, ValueError):
        return None


def clear_template_memory() -> None:
    """Forget the templates rbot.track(mesh=...) keeps in memory between calls."""
    _TEMPLATES.clear()


_TEMPLATES: dict = {}
