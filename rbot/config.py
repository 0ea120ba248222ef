"""TrackerConfig: every parameter of the tracker (SRT3D's defaults) and the presets."""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from .errors import InputError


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
    recovery: when a frame is lost, search hypotheses around its last good pose (no colour update).
    recovery_max_hypotheses: bound on the hypotheses tried per lost frame (each costs ~3/7 of a frame).
    normalised_confidence: divide the confidence by the colour model's own contrast
        (ColorHistograms.separability): image noise, which lowers both, does not read as loss.
    reference_separability: with normalised_confidence, divide by the separability the colour model had
        when initialised (reset or first frame): noise still cancels, a contaminated model hides no loss.
    global_search: with recovery, when the local search has failed, search the whole image: regions
        whose colours the colour model calls foreground, and pose hypotheses there (rbot.recovery.GlobalSearch).
    global_min_confidence: what a global-search candidate needs to be tried on the next frame.
    doubt_threshold: with recovery, a frame not lost but less confident than this gets the recovery
        hypotheses around its own pose, one taken if 0.05 higher (LocalSearch.second_opinion); 0: off.
    restart_threshold: with motion_prediction, a frame below this is tracked again from the pose
        given, the more confident of the two kept (rbot.recovery.restart); 0: off.
    restart_drop: also restart a frame whose confidence fell by more than this (rbot.recovery.doubtful).
    search_every / search_below: with motion_prediction, every search_every-th frame (0: never) below
        search_below tries a coarse view-sphere grid of rotations there (rbot.recovery.search_here).
    search_twins: with search_every, the best pose's silhouette twins (rbot.twins: a mug upside down) that
        score within 0.02 of it count as as good and the one nearest the track wins; False: the best.
    restart_min_px: restart only when the prediction moved the body's image by at least this much
        (rbot.motion.image_motion_px); 0 (default): always (5 px lost 8 points: docs/results.md).
    fast_motion_px: with motion_prediction, a frame whose predicted motion moves the body's image by
        this many px or more (rbot.motion.image_motion_px) is tracked with fast_motion_scales and
        fast_motion_iterations: a wider basin only where the motion is large; 0 turns it off.
    fast_motion_scales / fast_motion_iterations: the scales and correspondence iterations of such a frame.
    prior_rotation (per rad^2) / prior_translation (per m^2): a quadratic pull of every Newton step
        towards the frame's start (the prediction), for directions the image cannot tell apart; 0: off.
    global_only_last: the last this many iterations take only the global Newton steps; 0: off.
    average_last / average_min_confidence: a frame's pose is the mean of the poses after its last
        `average_last` iterations where it scores >= average_min_confidence (rbot.averaging); 0, 1: off.
    correction_frames: recent frames kept (~1 MB each at 640 x 512) to re-track from a late correction.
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
    normalised_confidence: bool = False
    reference_separability: bool = False
    global_search: bool = False
    global_min_confidence: float = 0.85
    correction_frames: int = 0
    doubt_threshold: float = 0.0
    restart_threshold: float = 0.0
    restart_drop: float = 0.0
    restart_min_px: float = 0.0
    search_every: int = 0
    search_below: float = 0.9
    search_twins: bool = True
    fast_motion_px: float = 0.0
    prior_rotation: float = 0.0
    prior_translation: float = 0.0
    fast_motion_scales: tuple = (9, 7, 5, 2, 1)
    fast_motion_iterations: int = 12
    global_only_last: int = 0
    average_last: int = 0
    average_min_confidence: float = 0.9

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
        most = min(self.n_corr_iterations, self.fast_motion_iterations)
        need(0 <= self.average_last <= most, f"average_last must be in 0..{most} (iterations), got {self.average_last}")
        need(0 <= self.global_only_last <= most, f"global_only_last must be in 0..{most}, got {self.global_only_last}")
        need(self.global_only_last == 0 or self.n_global_iterations, "global_only_last needs n_global_iterations >= 1")
        need(0 <= self.n_global_iterations <= self.n_update_iterations,
             "n_global_iterations must be in 0..n_update_iterations")
        need(self.learning_rate >= 0, "learning_rate must be >= 0")
        need(self.tikhonov_rotation >= 0 and self.tikhonov_translation >= 0, "Tikhonov parameters must be >= 0")
        need(0.0 <= self.lost_threshold <= 1.0 and 0.0 <= self.average_min_confidence <= 1.0,
             "lost_threshold and average_min_confidence must be in [0, 1]")
        need(self.occlusion_dilation_px >= 0, "occlusion_dilation_px must be >= 0")
        need(0.0 <= self.prediction_gain <= 2.0, "prediction_gain must be in [0, 2]")
        need(self.recovery_max_hypotheses >= 1, "recovery_max_hypotheses must be an integer >= 1")
        need(0.0 <= self.global_min_confidence <= 1.0, "global_min_confidence must be in [0, 1]")
        need(0 <= self.correction_frames <= 1000, "correction_frames must be in 0..1000")
        need(self.search_every >= 0, f"search_every must be >= 0 frames (0: off), got {self.search_every}")
        for name in ("doubt_threshold", "restart_threshold", "restart_drop", "search_below"):
            need(0.0 <= getattr(self, name) <= 1.0, f"{name} must be in [0, 1] (0: off), got {getattr(self, name)}")
        need(self.restart_min_px >= 0, f"restart_min_px must be >= 0 px, got {self.restart_min_px}")
        need(min(self.prior_rotation, self.prior_translation) >= 0, "prior_rotation and prior_translation must be >= 0")
        need(self.fast_motion_px >= 0, f"fast_motion_px must be >= 0 px (0: off), got {self.fast_motion_px}")
        need(all(int(x) == x for x in self.fast_motion_scales) and len(self.fast_motion_scales) >= 1
             and all(1 <= s <= 64 for s in self.fast_motion_scales),
             f"fast_motion_scales must be integers in 1..64, got {self.fast_motion_scales!r}")
        object.__setattr__(self, "fast_motion_scales", tuple(int(s) for s in self.fast_motion_scales))
        need(1 <= self.fast_motion_iterations <= 100, "fast_motion_iterations must be in 1..100")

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
        return cls(**{**_ICG, **overrides})


_ICG = dict(scales=(6, 4, 2, 1), standard_deviations=(15.0, 5.0, 3.5, 1.5), n_bins=16, function_amplitude=0.43,
            function_slope=0.5, min_continuous_distance=3.0, unconsidered_line_length=0.5, considered_line_length=20.0,
            n_corr_iterations=5, tikhonov_rotation=1000.0, tikhonov_translation=30000.0)


PRESETS = {"srt3d": TrackerConfig.srt3d, "icg": TrackerConfig.icg}

#: What `rbot track` adds to a preset by default: the best combination measured on rbot's sequences
#: (docs/results.md, ablation): constant-velocity prediction, recovery of lost frames, the
#: confidence normalised by the separability the colour model had when it was initialised, 16
#: histogram bins per channel, the wide basin (fast_motion_scales, fast_motion_iterations) for
#: frames whose predicted motion is 30 px or more, the restart of frames below 0.85 and, every 5th
#: frame below 0.9, the search of other rotations at the tracked position.
TRACK_DEFAULTS = dict(motion_prediction=True, recovery=True, normalised_confidence=True, n_bins=16,
                      reference_separability=True, fast_motion_px=30.0, restart_threshold=0.85, search_every=5)
