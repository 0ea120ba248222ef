"""Deprecated alias of rbot.bench.render (moved in rbot 0.2; the alias goes in 0.3)."""
import warnings

warnings.warn("rbot.render moved to rbot.bench.render; import it from there", DeprecationWarning, stacklevel=2)

from .bench.render import *  # noqa: E402,F401,F403
