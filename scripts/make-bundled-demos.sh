#!/usr/bin/env bash
# Re-records the bundled demo dataset, assets/demos/sim/: one human-paced simulated demo of
# each short task with its front and wrist cameras (160×120 JPEG), the ground truth and
# sim.json, as `volt sim demos` writes them. About 3 MB; table sorting (95 s, 4 MB) is left
# out: record it with `volt sim demos --task table-sorting`.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
# The dev build: its simulation crates are built at opt-level 3 (Cargo.toml), as the tests use them.
cargo build --locked -p volt
mkdir -p assets/demos
target/debug/volt sim demos --task pick-and-place,push-cup,tower-transfer,plug-insertion --n 1 --seed 0 \
  --camera-size 160x120 --out assets/demos/sim --force
