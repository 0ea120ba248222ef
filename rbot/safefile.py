"""Safe outputs: validate output paths before any work, write through a temporary file, rename.

A command never destroys a user's file: an output that is also an input is refused, and an
existing output is replaced only by a complete new file (never truncated by a failed run).
"""
from __future__ import annotations

import os
import re
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .errors import InputError


def natural_key(path) -> list:
    """Sort key that orders names by the numbers in them: 2.png before 10.png."""
    name = Path(path).name
    return [(0, int(tok), "") if tok.isdigit() else (1, 0, tok.lower()) for tok in re.split(r"(\d+)", name) if tok]


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _check_parent(path: Path, what: str, include_self: bool = False) -> None:
    """Refuse a path whose nearest existing ancestor (or itself, with include_self) is a file or unwritable."""
    parent = path if include_self else path.parent
    while not parent.exists():
        if parent == parent.parent:
            break
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        raise InputError(f"{what} {path} cannot be created: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{what} {path} cannot be written: no write permission in {parent}")


def check_output_file(path, inputs=(), what: str = "output file") -> Path:
    """Refuse an output file path that is a folder, lies under a file, is unwritable, or is one of
    the inputs (the same file under any name)."""
    path = Path(path)
    if path.exists() and path.is_dir():
        raise InputError(f"{what} {path} is an existing folder; give a file name")
    for inp in inputs:
        if inp is not None and _same_file(path, Path(inp)):
            raise InputError(f"{what} {path} is also an input ({inp}); writing it would destroy the input: "
                             "choose another name")
    _check_parent(path, what)
    if path.exists() and not os.access(path, os.W_OK):
        raise InputError(f"{what} {path} exists and is read-only")
    return path


def check_output_dir(path, inputs=(), what: str = "output folder") -> Path:
    """Refuse an output folder path that is an existing file, lies under a file, is unwritable, or
    is one of the inputs (inputs inside it that a writer would replace are the writer's check,
    rbot.cli.common.refuse_inputs_at_outputs)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{what} {path} is an existing file, not a folder; give a folder name")
    _check_parent(path, what, include_self=True)
    for inp in inputs:
        if inp is not None and path.exists() and _same_file(path, Path(inp)):
            raise InputError(f"{what} {path} is also an input ({inp}): choose another folder")
    return path


def temp_beside(path, suffix: str | None = None, what: str = "output file") -> Path:
    """A new empty temporary file in the folder of `path` (created if needed), with the same suffix
    (writers that pick a format by suffix still work). An OS error is an InputError naming `path`."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix if suffix is not None else path.suffix,
                                   dir=path.parent)
    except OSError as exc:
        raise InputError(f"{what} {path} cannot be written: {exc.strerror or exc}") from None
    os.close(fd)
    return Path(tmp)


def replace_into(tmp, path, what: str = "output file") -> None:
    """Give a finished temporary file the usual permissions and rename it onto `path`; an OS error
    is an InputError naming `path` (not the temporary file)."""
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except OSError as exc:
        raise InputError(f"{what} {path} cannot be written: {exc.strerror or exc}") from None


@contextmanager
def atomic_path(path, suffix: str | None = None, what: str = "output file"):
    """Yields a temporary path beside `path`; on success it is renamed onto `path`, on any error it
    is removed and `path` is left as it was. An OS error on the temporary file or on `path` (a
    folder in the way, no such folder, no permission, disk full) is an InputError naming `path`."""
    path = Path(path)
    tmp = temp_beside(path, suffix, what)
    try:
        yield tmp
        replace_into(tmp, path, what)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if exc.filename is not None and str(exc.filename) in (str(tmp), str(path)):
            raise InputError(f"{what} {path} cannot be written: {exc.strerror or exc}") from None
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
