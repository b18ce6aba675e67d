#!/usr/bin/env bash
# The whole test suite, with every set-up step it needs, on a fresh machine:
#   scripts/test.sh
# Builds the `dail` binary (the integration tests launch it as learner and actor processes),
# then runs every unit and integration test in release mode.
set -euo pipefail
cd "$(dirname "$0")/.."

cargo build --release --locked -p dail-launch
cargo test --release --locked --workspace
