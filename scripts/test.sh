#!/usr/bin/env bash
# Runs the whole test suite in the project's environment (built first if needed).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup_env.sh"
cd "$ROOT"
exec "${RBOT_VENV:-$ROOT/.venv}/bin/python" -m pytest -q "$@"
