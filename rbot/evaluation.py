"""Deprecated alias of rbot.bench.protocol (moved in rbot 0.2; the alias goes in 0.3)."""
import warnings

warnings.warn("rbot.evaluation moved to rbot.bench.protocol; import it from there", DeprecationWarning, stacklevel=2)

from .bench.protocol import *  # noqa: E402,F401,F403
from .bench.report import markdown_table, plot_results, write_report  # noqa: E402,F401
