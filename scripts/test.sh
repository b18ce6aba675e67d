#!/usr/bin/env bash
# The whole test suite, with every set-up step it needs, on a fresh machine:
#   scripts/test.sh
# Fetches the MuJoCo library and the Adroit models if they are not there yet
# (scripts/setup_mujoco.sh; a no-op once done), installs the pinned Python packages that some
# tests run into .venv/ (scripts/setup_python.sh; a no-op once done), builds the `dail` binary
# (the integration tests launch it as learner and actor processes) with the `link` feature (actor
# hosts beyond one machine: iceoryx2's link over Zenoh, tested on two iceoryx2 domains), then
# runs every unit and integration test in release mode, and ends with one totals line.
set -euo pipefail
cd "$(dirname "$0")/.."

./scripts/setup_mujoco.sh
./scripts/setup_python.sh
cargo build --release --locked -p dail-launch --features link
log=$(mktemp)
trap 'rm -f "$log"' EXIT
set +e
cargo test --release --locked --workspace --features dail-launch/link 2>&1 | tee "$log"
status=${PIPESTATUS[0]}
set -e
totals=$(awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
             END { printf "%d passed, %d failed", p, f }' "$log")
echo
echo "$totals"
exit "$status"
