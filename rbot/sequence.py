"""Deprecated alias of rbot.bench.sequence (moved in rbot 0.2; the alias goes in 0.3)."""
import warnings

warnings.warn("rbot.sequence moved to rbot.bench.sequence; import it from there", DeprecationWarning, stacklevel=2)

from .bench.sequence import *  # noqa: E402,F401,F403
