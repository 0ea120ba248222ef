#!/usr/bin/env bash
# Builds (or refreshes) the project's virtual environment: Debian packages for headless
# OpenGL, a venv, and every Python dependency.  Safe to re-run; skips work already done.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${RBOT_VENV:-$ROOT/.venv}"

as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }
apt_updated=0
apt_install() {
    if [ "$apt_updated" -eq 0 ]; then as_root apt-get update -qq; apt_updated=1; fi
    DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq "$@" >/dev/null
}

# 1. OSMesa (off-screen software OpenGL) and libGL (pyglet loads it even headless).
if ! ldconfig -p | grep -q 'libOSMesa.so' || ! ldconfig -p | grep -q 'libGL.so.1'; then
    echo "[setup] installing libosmesa6 libgl1 with apt-get"
    apt_install libosmesa6 libgl1
fi

# 2. A Python 3.10+ and a venv.
PY="${PYTHON:-}"
if [ -z "$PY" ]; then
    for cand in python3.11 python3.12 python3.10 python3; do
        if command -v "$cand" >/dev/null; then PY="$cand"; break; fi
    done
fi
[ -n "$PY" ] || { echo "[setup] no python3 found: apt-get install python3" >&2; exit 1; }
if [ ! -x "$VENV/bin/python" ]; then
    echo "[setup] creating virtual environment $VENV"
    if ! "$PY" -m venv "$VENV" 2>/dev/null; then
        rm -rf "$VENV"
        apt_install python3-venv
        "$PY" -m venv "$VENV"
    fi
fi
PIP=("$VENV/bin/python" -m pip -q --disable-pip-version-check)

# 3. Python packages, only when pyproject.toml or this script changed since the last run.
stamp="$VENV/.rbot-setup-stamp"
want="$(cat "$ROOT/pyproject.toml" "$ROOT/scripts/setup_env.sh" "$ROOT/scripts/repin_pyrender.py" | sha256sum | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ] || ! "$VENV/bin/python" -c "import rbot, pyrender" 2>/dev/null; then
    echo "[setup] installing Python dependencies into $VENV"
    wheels="$VENV/wheels"
    mkdir -p "$wheels"
    "${PIP[@]}" download --no-deps -d "$wheels" pyrender==0.1.45 2>/dev/null
    "$VENV/bin/python" "$ROOT/scripts/repin_pyrender.py" "$wheels/pyrender-0.1.45-py3-none-any.whl" "$wheels/repinned" >/dev/null
    "${PIP[@]}" install -e "$ROOT[render,dev,cluster]"
    "${PIP[@]}" install --no-deps "$wheels/repinned/pyrender-0.1.45-py3-none-any.whl"
    "$VENV/bin/python" -m pip check
    echo "$want" > "$stamp"
fi
