#!/usr/bin/env bash
# Benchmark of the label editor (not part of the test suite), as the README's first command
# gives it to users: the release web app (scripts/build-web.sh --release: wasm-opt -Oz,
# precompressed) served by the same debug build of `volt` that `scripts/demo.sh` runs. Prints
# the wasm's size on the wire as `volt serve` sends it (uncompressed, gzip, brotli); then, in
# headless Chromium over loopback, the time to the first drawn episode and the frame rate
# while playing a 1000-frame episode with three cameras (a recording made by make_recording,
# ~40 KB JPEG frames).
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
dir=target/bench-editor
mkdir -p "$dir"

cargo build --locked -p volt --bin volt --example make_recording
bash scripts/build-web.sh --release --dist "$dir/dist"

recording=$dir/three_cameras_1000.mcap
[ -f "$recording" ] || target/debug/examples/make_recording "$recording" 144
rm -rf "$dir/labels"
target/debug/volt label "$recording" --method uniform --out "$dir/labels" >/dev/null
export CHROMEDRIVER=${CHROMEDRIVER:-$(command -v chromedriver)}
cargo bench --locked --profile dev -p volt-tests --bench editor -- "$recording" "$dir/labels" "$dir/dist"
