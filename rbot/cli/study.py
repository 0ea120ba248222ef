"""`rbot study`: a grid of TrackerConfig overrides x datasets, one table and one plot, resumable."""
from __future__ import annotations

import json
from pathlib import Path


def add_parser(sub):
    p = sub.add_parser("study", help="a parameter study: a grid of TrackerConfig values x datasets (resumable)")
    p.add_argument("roots", nargs="+", help="datasets (RBOT, BCOT or BOP layout)")
    p.add_argument("--grid", action="append", default=[], metavar="SECTION.FIELD=V1,V2,...",
                   help="a TrackerConfig parameter and its values (repeatable: the study runs every combination); "
                        "values as JSON, a list for tuple fields: --grid 'lines.scales=[[5,2,2,1],[6,4,2,1]]'")
    p.add_argument("--preset", default="srt3d", choices=["srt3d", "icg"])
    p.add_argument("--track-defaults", action="store_true", help="start every configuration from rbot track's defaults")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="a TrackerConfig parameter fixed for the whole study (repeatable)")
    p.add_argument("--protocol", nargs="+", default=["rbot"], choices=["rbot", "no-resets"],
                   help="RBOT protocol (resets to the truth after a failure), no resets, or both")
    p.add_argument("--objects", nargs="+", default=None)
    p.add_argument("--variants", nargs="+", default=None)
    p.add_argument("--frame-step", type=int, default=1)
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--mesh-unit", default=None, help="unit of the datasets' meshes (default: millimetres)")
    p.add_argument("--symmetry", action="append", default=[], metavar="OBJECT=AXIS[@X,Y,Z][:N]",
                   help="adds the symmetry-aware success for that object (repeatable)")
    p.add_argument("--out", default=None, help="study folder (default FIRST_ROOT/study); an existing study there "
                                                "with the same arguments is resumed")
    p.add_argument("--workers", type=int, default=1, help="run the sequences in N processes")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run them on a Dask cluster")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run)


def parse_grid(items) -> dict:
    """{'histograms.n_bins': [16, 32]} from ['histograms.n_bins=16,32']; a value list in JSON
    ('lines.scales=[[5,2],[4,1]]') is taken as the list of values. Field names and values are checked by the caller."""
    from ..errors import InputError

    axes = {}
    for item in items:
        name, sep, text = item.partition("=")
        name, text = name.strip(), text.strip()
        if not sep or not name or not text:
            raise InputError(f"--grid {item!r}: expected SECTION.FIELD=V1,V2,... (e.g. histograms.n_bins=16,32)")
        if name in axes:
            raise InputError(f"--grid names {name} twice; give all its values in one --grid")
        try:
            if text.startswith("["):
                values = json.loads(text)
            else:
                values = [json.loads(v.strip().lower() if v.strip().lower() in ("true", "false") else v.strip())
                          for v in text.split(",")]
        except (ValueError, RecursionError):  # JSONDecodeError, 5000-digit integers, deep nesting
            raise InputError(f"--grid {item!r}: the values must be numbers, true/false or a JSON list") from None
        if not isinstance(values, list) or not values:
            raise InputError(f"--grid {item!r}: no values")
        axes[name] = [tuple(v) if isinstance(v, list) else v for v in values]
    return axes


def run(args) -> int:
    from ..bench.parallel import check_execution
    from ..bench.study import run_study
    from ..config import PRESETS, TRACK_DEFAULTS, TrackerConfig
    from ..errors import InputError
    from .evaluate import ScorerFactory, TrackerFactory, check_symmetry_bodies, parse_settings, parse_symmetry

    check_execution(args.workers, args.scheduler)
    axes = parse_grid(args.grid)
    for name in axes:
        try:
            TrackerConfig().value(name)
        except InputError as e:
            raise InputError(f"--grid {name}: {str(e).split(': ', 1)[1]}") from None
    base = dict(TRACK_DEFAULTS) if args.track_defaults else {}
    base.update(parse_settings(args.set))
    if args.mesh_unit is not None:
        from ..body import parse_unit

        parse_unit(args.mesh_unit)

    def check_config(overrides):
        """The whole configuration the overrides resolve to, and rbot's version (the study's run key)."""
        from .. import __version__

        try:
            return {"rbot": __version__, **PRESETS[args.preset](overrides).to_flat_dict()}
        except InputError as e:
            raise InputError(f"configuration {overrides}: {e}") from None

    both = sorted(set(axes) & {item.partition("=")[0].strip() for item in args.set})
    if both:
        raise InputError(f"{', '.join(both)} given both in --grid and in --set: the grid's values would replace the "
                         "--set value; give each field in one of them")
    symmetry = parse_symmetry(args.symmetry)
    if symmetry:
        from ..bench.layouts import open_dataset

        check_symmetry_bodies(symmetry, [open_dataset(r) for r in args.roots], args.mesh_unit)
    scorer = ScorerFactory(args.mesh_unit, symmetry) if symmetry else None
    out = args.out or str(Path(args.roots[0]) / "study")
    done = run_study(out, args.roots, axes, lambda ov: TrackerFactory(args.preset, mesh_unit=args.mesh_unit, **ov),
                     base, args.preset, args.protocol, args.frame_step, args.max_frames, args.objects, args.variants,
                     scorer, args.workers, args.scheduler, progress=not args.quiet, check_config=check_config)
    print((Path(out) / "study.md").read_text(), end="")
    print(f"{len(done)} runs; table {Path(out) / 'study.md'}, plot {Path(out) / 'study.png'}")
    return 0
