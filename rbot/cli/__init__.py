"""The `rbot` command line: one module per command (precompute, track, evaluate, study, render-sequence and demo)."""
from __future__ import annotations

import argparse
import sys

from .. import __version__
from ..errors import RbotError
from . import evaluate, precompute, sequences, study, track
from .evaluate import make_tracker_factory

__all__ = ["build_parser", "main", "make_tracker_factory"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rbot", description="Sparse region-based 6-DoF object tracking on a CPU.")
    parser.add_argument("--version", action="version", version=f"rbot {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    precompute.add_parser(sub)
    sequences.add_render_sequence_parser(sub)
    evaluate.add_parser(sub)
    sequences.add_demo_parser(sub)
    track.add_parser(sub)
    study.add_parser(sub)
    return parser


#: Options whose value may start with a minus sign (a box left of or above the image: -300,10,100,100),
#: which argparse would otherwise take for an option.
_SIGNED_VALUES = ("--init-box",)


def _join_signed_values(argv: list) -> list:
    """['--init-box', '-300,10,100,100'] -> ['--init-box=-300,10,100,100']."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else None
        if a in _SIGNED_VALUES and isinstance(nxt, str) and len(nxt) > 1 and nxt[0] == "-" \
                and (nxt[1].isdigit() or nxt[1] == "."):
            out.append(f"{a}={nxt}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(_join_signed_values(list(sys.argv[1:] if argv is None else argv)))
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except RbotError as exc:
        print(f"rbot {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # disk full, permissions changed during the run, ...: no traceback, outputs intact
        print(f"rbot {args.command}: error: {exc.strerror or exc}" + (f": {exc.filename}" if exc.filename else ""),
              file=sys.stderr)
        return 1
    except MemoryError:  # a size no check foresaw: one line, outputs intact (they are written at the end)
        print(f"rbot {args.command}: error: out of memory; use smaller sizes (frames, views, image size) or "
              "a machine with more memory", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
