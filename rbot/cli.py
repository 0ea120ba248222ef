"""The `rbot` command line: precompute, render-sequence, evaluate, demo."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import __version__
from .errors import RbotError


def _add_precompute(sub):
    p = sub.add_parser("precompute", help="compute and cache the sparse viewpoint model of a mesh")
    p.add_argument("mesh", help="mesh file (OBJ, PLY, STL, ...)")
    p.add_argument("--unit", required=True, help="mesh unit: mm, cm, m, or metres per unit (e.g. 0.001)")
    p.add_argument("-o", "--out", required=True, help="output template file (.npz)")
    p.add_argument("--n-divides", type=int, default=4, help="icosphere subdivisions (4 -> 2562 views)")
    p.add_argument("--n-points", type=int, default=200, help="contour points per view")
    p.add_argument("--sphere-radius", type=float, default=0.8, help="view distance in metres")
    p.add_argument("--image-size", type=int, default=2000, help="probe resolution of a view (px)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_precompute)


def _cmd_precompute(args) -> int:
    from .body import Body
    from .templates import TemplateConfig, generate_templates

    body = Body.from_file(args.mesh, args.unit)
    cfg = TemplateConfig(n_divides=args.n_divides, n_points=args.n_points, sphere_radius=args.sphere_radius,
                         image_size=args.image_size, seed=args.seed)
    t0 = time.perf_counter()
    templates = generate_templates(body, cfg, progress=not args.quiet)
    seconds = time.perf_counter() - t0
    out = templates.save(args.out)
    size_mb = out.stat().st_size / 1e6
    print(f"{body.name}: {templates.n_views} views x {templates.n_points} points, diameter "
          f"{body.diameter * 1000:.1f} mm, {seconds:.1f} s, {out} ({size_mb:.1f} MB)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rbot", description="Sparse region-based 6-DoF object tracking on a CPU.")
    parser.add_argument("--version", action="version", version=f"rbot {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_precompute(sub)
    for name in ("render_sequence", "evaluate", "demo", "track"):
        try:
            mod = __import__(f"rbot.cli_{name}", fromlist=["add_parser"])
        except ImportError:
            continue
        mod.add_parser(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except RbotError as exc:
        print(f"rbot {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
