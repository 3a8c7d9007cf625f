#!/usr/bin/env bash
# Create the throwaway venv that runs Waymo's reference code (outside the repo; never a project dependency).
# Usage: bash scripts/official/setup_venv.sh [VENV_DIR]   (default /work/venvs/waymo-gt; needs python3.11)
set -euo pipefail
VENV="${1:-/work/venvs/waymo-gt}"
HERE="$(cd "$(dirname "$0")" && pwd)"
python3.11 -m venv "$VENV"
"$VENV/bin/pip" install -q --upgrade pip
"$VENV/bin/pip" install -q -r "$HERE/requirements.txt"
"$VENV/bin/pip" install -q --no-deps "waymo-open-dataset-tf-2-12-0==1.6.7"
"$VENV/bin/python" -c "from waymo_open_dataset.utils import occupancy_flow_grids; import tensorflow as tf; print('ok, tf', tf.__version__)"
