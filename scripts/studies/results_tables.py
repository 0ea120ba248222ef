"""Print the success tables of `rbot evaluate` report folders (results.json) as markdown, for
docs/results.md.  Usage: .venv/bin/python scripts/studies/results_tables.py DIR [DIR ...]"""
import json
import sys
from pathlib import Path

from rbot.bench.protocol import RunResult
from rbot.bench.report import markdown_table

for d in sys.argv[1:]:
    rows = json.loads((Path(d) / "results.json").read_text())
    res = [RunResult(**r) for r in rows]
    ms = sorted(r.ms_median for r in res if r.variant != "d_occlusion_modeled")
    print(f"### {Path(d).name}\n")
    print(markdown_table(res))
    print(f"\nmedian of the per-run median times (one body): {ms[len(ms) // 2]:.2f} ms\n")
