#!/usr/bin/env bash
# The mutation harness's long run over every reader:
#   bash scripts/fuzz.sh [--cases N] [--format F] [--seed S]
# Builds volt and volt-fuzz (debug, as the tests build them), then prints per format the cases
# run and how many were read, refused and crashed; the first crashing case's files are kept
# under target/fuzz/<format>/case-N for a regression fixture. Exits 1 if any case crashed.
# The test suite runs a short fixed-seed subset (tests/tests/fuzz_readers.rs).
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
cargo build --locked -p volt -p volt-tests --bin volt --bin volt-fuzz
exec target/debug/volt-fuzz "$@"
