#!/usr/bin/env bash
# Regenerates configs/: one documented TOML per task, this build's defaults, every key with
# its doc comment (the output of `dail config --all configs`). Run it after changing a default,
# a doc comment of a config field, or the list of tasks; the integration test
# `cli_help::configs_match_this_build` fails until then.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -p dail-launch --features link
target/release/dail config --all configs
