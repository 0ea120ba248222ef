"""Deprecated alias of rbot.bench.dataset (moved in rbot 0.2; the alias goes in 0.3)."""
import warnings

warnings.warn("rbot.dataset moved to rbot.bench.dataset; import it from there", DeprecationWarning, stacklevel=2)

from .bench.dataset import *  # noqa: E402,F401,F403
