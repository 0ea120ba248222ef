"""Deprecated alias of rbot.bench.metrics (moved in rbot 0.2; the alias goes in 0.3)."""
import warnings

warnings.warn("rbot.metrics moved to rbot.bench.metrics; import it from there", DeprecationWarning, stacklevel=2)

from .bench.metrics import *  # noqa: E402,F401,F403
