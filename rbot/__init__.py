"""rbot: sparse region-based 6-DoF tracking of known rigid objects in colour video, on a CPU.

Pipeline: mesh -> Body -> Templates (offline) -> Tracker.track(frame, T_camera_body) -> pose.
Importing rbot never imports OpenGL, the renderer or the evaluation (rbot.bench).
"""
__version__ = "0.2.0"

from .body import Body
from .camera import RBOT_INTRINSICS, Intrinsics
from .config import TrackerConfig
from .errors import DatasetError, InputError, MeshError, RbotError, RenderError, TemplateFileError
from .geometry import check_pose, exp_se3, invert, log_se3
from .multi import MultiTracker
from .template_cache import load_or_generate
from .template_generation import generate_templates
from .templates import TemplateConfig, Templates
from .tracker import Tracker, TrackResult, track

__all__ = [
    "__version__", "Body", "Intrinsics", "RBOT_INTRINSICS", "RbotError", "InputError", "MeshError",
    "TemplateFileError", "DatasetError", "RenderError", "check_pose", "exp_se3", "log_se3", "invert",
    "TemplateConfig", "Templates", "generate_templates", "load_or_generate",
    "MultiTracker", "Tracker", "TrackerConfig", "TrackResult", "track",
]
