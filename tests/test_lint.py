"""The code stays clean by the rule set in pyproject.toml ([tool.ruff]: pycodestyle errors and
warnings, pyflakes, bugbear and import order at 120 columns) and by pyflakes itself, which does
not honour `noqa` (re-exports are declared in `__all__`). Both run here, so the test command runs them."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PATHS = ["rbot", "tests", "scripts"]


def _run(module, *args):
    return subprocess.run([sys.executable, "-m", module, *args], cwd=ROOT, capture_output=True, text=True)


def test_ruff_is_clean():
    r = _run("ruff", "check", "--no-cache", *PATHS)
    assert "No module named ruff" not in r.stderr, "ruff is missing: scripts/setup_env.sh installs it (.[dev])"
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]


def test_pyflakes_is_clean():
    r = _run("pyflakes", *PATHS)
    assert "No module named pyflakes" not in r.stderr, "pyflakes is missing: scripts/setup_env.sh installs it (.[dev])"
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
