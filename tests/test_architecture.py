"""The walls of the architecture (docs/architecture.md): the product never imports OpenGL, the
renderer, matplotlib or the evaluation package; the evaluation package never imports tracker
internals (it sees a tracker only through track() and reset()); modules and classes stay small."""
import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "rbot"
# `python -m rbot` (the command line)
NOT_CORE = {"__main__.py"}
CORE = sorted([p for p in PKG.glob("*.py") if p.name not in NOT_CORE] + list((PKG / "backends").glob("*.py")))
BENCH = sorted((PKG / "bench").glob("*.py"))
FORBIDDEN_IN_CORE = ("OpenGL", "pyrender", "pyglet", "matplotlib", "rbot.bench", "rbot.cli", "skimage")
TRACKER_INTERNALS = ("rbot.tracker", "rbot.multi", "rbot.backends", "rbot._kernels", "rbot.method", "rbot.recovery",
                     "rbot.correspondence", "rbot.optimizer", "rbot.histograms", "rbot.config", "rbot.motion",
                     "rbot.templates", "rbot.template_generation", "rbot.undistort")


def imported_modules(path: Path) -> set[str]:
    """Absolute names of every module a file imports, at any depth (lazy imports included)."""
    pkg = ".".join(path.relative_to(PKG.parent).with_suffix("").parts[:-1])
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            out.add(mod)
            out |= {f"{mod}.{a.name}" for a in node.names}
    return out


@pytest.mark.parametrize("path", CORE, ids=lambda p: str(p.relative_to(PKG)))
def test_core_never_imports_rendering_plots_or_the_evaluation(path):
    bad = sorted(m for m in imported_modules(path) if any(m == f or m.startswith(f + ".") for f in FORBIDDEN_IN_CORE))
    assert not bad, f"{path.name} imports {bad}"


@pytest.mark.parametrize("path", BENCH, ids=lambda p: p.name)
def test_evaluation_never_imports_tracker_internals(path):
    bad = sorted(m for m in imported_modules(path) if any(m == f or m.startswith(f + ".") for f in TRACKER_INTERNALS))
    assert not bad, f"rbot/bench/{path.name} imports {bad}"


def test_import_rbot_loads_no_opengl_matplotlib_or_evaluation():
    code = ("import sys, rbot, rbot.tracker, rbot.multi, rbot.io, rbot.overlay, rbot.undistort, "
            "rbot.backends.numpy_ref\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('OpenGL', 'pyrender', 'pyglet', 'matplotlib')"
            " or m.startswith('rbot.bench') or m.startswith('rbot.cli')]\n"
            "print(','.join(sorted(bad)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == ""


def test_the_walls_are_seen_by_the_check(tmp_path):
    """The import scan itself finds lazy and relative imports (a check that cannot fail proves nothing)."""
    f = PKG / "backends" / "_probe_for_test.py"
    f.write_text("def f():\n    from ..bench import render\n    import matplotlib.pyplot\n")
    try:
        found = imported_modules(f)
    finally:
        f.unlink()
    assert "rbot.bench.render" in found and "matplotlib.pyplot" in found


def test_modules_and_classes_stay_small():
    for path in sorted(PKG.rglob("*.py")):
        text = path.read_text()
        n = len(text.splitlines())
        head = text[:1500].lower()
        assert n <= 420 or "why one module" in head, f"{path.relative_to(PKG)} has {n} lines and no reason at its top"
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ClassDef):
                size = node.end_lineno - node.lineno + 1
                assert size <= 200, f"class {node.name} in {path.name} has {size} lines"


def test_tracker_backend_still_compares_equal_to_its_name(templates_cache):
    from rbot import Intrinsics, Tracker, TrackerConfig

    _, t = templates_cache("house", n_divides=1, n_points=60)
    tr = Tracker(t, Intrinsics(160.0, 160.0, 79.5, 63.5, 160, 128), TrackerConfig(lines=dict(n_lines=60)),
                 backend="numpy")
    assert tr.backend == "numpy" and tr.backend != "numba" and tr.backend.name == "numpy"


def import_graph() -> dict:
    """{module: the rbot modules it imports, lazy imports included}; package __init__ modules left
    out (they gather names for users and import everything below them)."""
    def name(p):
        return ".".join(p.relative_to(PKG.parent).with_suffix("").parts)

    files = {name(p): p for p in PKG.rglob("*.py") if p.name != "__init__.py"}
    return {m: sorted({i for i in imported_modules(p) if i in files and i != m}) for m, p in files.items()}


def cycles(graph: dict) -> list:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    found = cycles(import_graph())
    assert not found, f"import cycles (lazy imports count): {found}"


def test_the_cycle_check_sees_a_cycle():
    assert cycles({"a": ["b"], "b": ["c"], "c": ["a"], "d": ["a"]}) == [["a", "b", "c"]]
    assert cycles({"a": ["b"], "b": []}) == []
    assert "rbot.tracker" in import_graph()["rbot.multi"]  # the graph holds real edges
