"""Which dataset layout a root is in (RBOT, BCOT or BOP) and its reader (open_dataset)."""
from __future__ import annotations

from ..errors import DatasetError, InputError
from .bcot import BcotDataset
from .bop import BopDataset
from .dataset import RbotDataset, check_root

FORMATS = ("rbot", "bcot", "bop")


def detect_format(root) -> str:
    """'rbot', 'bcot' or 'bop' from the files in a dataset root."""
    root = check_root(root)
    if (root / "poses_first.txt").is_file():
        return "rbot"
    subdirs = [d for d in root.iterdir() if d.is_dir()]
    if any((d / "K.txt").is_file() for d in subdirs):
        return "bcot"
    if any((d / "scene_gt.json").is_file() for d in subdirs) or any(
            (s / "scene_gt.json").is_file() for d in subdirs for s in d.iterdir() if s.is_dir()):
        return "bop"
    raise DatasetError(f"{root} is in no dataset layout rbot reads: RBOT has poses_first.txt, BCOT has "
                       "<scene>/K.txt, BOP has [<split>/]<scene>/scene_gt.json")


def open_dataset(root, format: str = "auto"):
    """The dataset at `root` in the RBOT, BCOT or BOP layout (format 'auto' detects it)."""
    fmt = detect_format(root) if format == "auto" else format
    if fmt == "rbot":
        return RbotDataset(root)
    if fmt == "bcot":
        return BcotDataset(root)
    if fmt == "bop":
        return BopDataset(root)
    raise InputError(f"unknown dataset format {format!r}; use auto, {', '.join(FORMATS)}")
