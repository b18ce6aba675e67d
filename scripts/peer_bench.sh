#!/usr/bin/env bash
# Builds the Python peer stack in a git-ignored venv (.venv-peer: gymnasium, stable-baselines3,
# sb3-contrib and imitation from PyPI, pinned to versions that install together), builds dail,
# and runs scripts/peer_bench.py, which prints dail's figures and the peers' side by side.
# Arguments go to peer_bench.py (e.g. --seeds 0 --no-gail). Expect about 3 GB of wheels on the
# first run (PyPI's torch wheel brings its CUDA libraries) and 20–40 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=.venv-peer
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import imitation, sb3_contrib" 2>/dev/null; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check \
        numpy==1.26.4 gymnasium==0.29.1 stable-baselines3==2.2.1 sb3-contrib==2.2.1 \
        imitation==1.0.1 torch==2.15.0
fi
cargo build --release --locked -p dail-launch
exec "$venv/bin/python" scripts/peer_bench.py "$@"
