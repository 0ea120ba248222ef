"""Compute backends: the per-frame stages of the method behind one interface (rbot.backends.base).

'numpy' is the readable reference statement of the method; 'numba' runs the same arithmetic in
compiled kernels (rbot._kernels) and agrees with it to 1e-9 (tests/test_tracker.py).
"""
from __future__ import annotations

from ..errors import InputError
from .base import Backend

__all__ = ["Backend", "make_backend", "numba_available"]


def numba_available() -> bool:
    """Whether numba imports (installed, and built for this numpy): the compiled kernels need it."""
    import importlib

    try:
        importlib.import_module("numba")
    except ImportError:
        return False
    return True


def make_backend(name: str = "auto") -> Backend:
    """A new backend instance ('auto': numba if installed, else numpy); each tracker owns one."""
    if name == "auto":
        name = "numba" if numba_available() else "numpy"
    if name == "numba":
        if not numba_available():
            raise InputError("backend='numba' needs the numba package (pip install numba); or use backend='numpy'")
        from .compiled import CompiledBackend

        return CompiledBackend()
    if name == "numpy":
        from .numpy_ref import NumpyBackend

        return NumpyBackend()
    raise InputError(f"backend must be 'auto', 'numba' or 'numpy', got {name!r}")
