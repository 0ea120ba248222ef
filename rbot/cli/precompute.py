"""`rbot precompute`: the sparse viewpoint model of a mesh, into a checked template file."""
from __future__ import annotations

import time


def add_parser(sub):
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
    p.set_defaults(func=run)


def run(args) -> int:
    from ..body import Body
    from ..errors import InputError, TemplateFileError
    from ..safefile import check_output_file
    from ..template_generation import generate_templates
    from ..templates import TemplateConfig

    out_path = check_output_file(args.out, inputs=[args.mesh], what="template file")
    if out_path.suffix.lower() != ".npz":
        raise InputError(f"template file {out_path} must end in .npz")
    if out_path.is_file():  # replace an rbot template file (even a damaged one), nothing else
        from ..templates import Templates

        with open(out_path, "rb") as fh:
            is_zip = fh.read(4) == b"PK\x03\x04"
        try:
            Templates.load(out_path)
            ours = True
        except TemplateFileError as exc:
            ours = is_zip and "not an rbot template file" not in str(exc)
        if not ours:
            raise InputError(f"{out_path} exists and is not an rbot template file; rbot precompute will not "
                             "replace it: choose another name")
    cfg = TemplateConfig(n_divides=args.n_divides, n_points=args.n_points, sphere_radius=args.sphere_radius,
                         image_size=args.image_size, seed=args.seed)
    body = Body.from_file(args.mesh, args.unit)
    t0 = time.perf_counter()
    templates = generate_templates(body, cfg, progress=not args.quiet)
    seconds = time.perf_counter() - t0
    out = templates.save(args.out)
    size_mb = out.stat().st_size / 1e6
    print(f"{body.name}: {templates.n_views} views x {templates.n_points} points, diameter "
          f"{body.diameter * 1000:.1f} mm, {seconds:.1f} s, {out} ({size_mb:.1f} MB)")
    from ..twins import twins_report

    print(f"{body.name}: {twins_report(templates)}")
    return 0
