#!/usr/bin/env bash
# The main job on a bundled default: render a short RBOT-style sequence of a bundled mesh,
# track it, print success rate and ms/frame, and write an overlay image strip.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup_env.sh"
cd "$ROOT"
exec "${RBOT_VENV:-$ROOT/.venv}/bin/rbot" demo "$@"
