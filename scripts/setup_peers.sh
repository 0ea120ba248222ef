#!/usr/bin/env bash
# Builds .venv-peers: OpenCV's contrib build (cv2.rapid: RAPID, OLS, GOS trackers) beside rbot's
# dataset and evaluation code. opencv-contrib-python-headless and opencv-python-headless write the
# same cv2/ folder, so the peers live in their own environment; 5.x breaks OLS/GOS (stack.md).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${RBOT_PEERS_VENV:-$ROOT/.venv-peers}"
PY="${PYTHON:-python3}"
[ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
"$VENV/bin/python" -m pip -q --disable-pip-version-check install numpy scipy trimesh tqdm matplotlib \
    "opencv-contrib-python-headless==4.14.0.94"
"$VENV/bin/python" -m pip -q --disable-pip-version-check install --no-deps -e "$ROOT"
"$VENV/bin/python" -c "import cv2; assert hasattr(cv2.rapid, 'GOSTracker_create'), cv2.__version__; print('cv2', cv2.__version__, 'with rapid')"
