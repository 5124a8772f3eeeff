#!/usr/bin/env bash
# Benchmark of the label editor (not part of the test suite): the release web app's size after
# wasm-opt (npm's binaryen: trunk's own download of wasm-opt fails here and Debian's binaryen is
# old), raw and gzip -9; then, in headless Chromium against `volt serve` over loopback,
# the time to the first drawn episode and the frame rate while playing a 1000-frame episode
# with three cameras (a recording made by make_recording, ~40 KB JPEG frames).
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
dir=target/bench-editor
mkdir -p "$dir"

cargo build --release -p volt --bin volt --example make_recording
trunk --config trunk.toml build --offline --release --dist "$dir/dist"
wasm=$(ls "$dir"/dist/*.wasm)
if [ ! -x "$dir/node/node_modules/.bin/wasm-opt" ]; then
  mkdir -p "$dir/node"
  npm install --prefix "$dir/node" --no-audit --no-fund binaryen@latest >/dev/null
fi
"$dir/node/node_modules/.bin/wasm-opt" -Oz --enable-bulk-memory --enable-nontrapping-float-to-int \
  --enable-sign-ext --enable-mutable-globals "$wasm" -o "$dir/opt.wasm"
cp "$dir/opt.wasm" "$wasm"
raw=$(stat -c %s "$dir/opt.wasm")
gz=$(gzip -9 -c "$dir/opt.wasm" | wc -c)
printf 'release wasm after wasm-opt -Oz: %s bytes; gzip -9: %s bytes\n' "$raw" "$gz"

recording=$dir/three_cameras_1000.mcap
[ -f "$recording" ] || target/release/examples/make_recording "$recording" 144
rm -rf "$dir/labels"
target/release/volt label "$recording" --method uniform --out "$dir/labels" >/dev/null
export CHROMEDRIVER=${CHROMEDRIVER:-$(command -v chromedriver)}
cargo bench --locked -p volt-tests --bench editor -- "$recording" "$dir/labels" "$dir/dist"
