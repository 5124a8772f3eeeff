#!/usr/bin/env bash
# Builds the browser app (web/index.html, trunk) as `volt serve` and `volt demo` hand it out.
#   bash scripts/build-web.sh [--release] [--dist DIR]    (default DIR: dist)
# --release: trunk's release profile, the wasm shrunk by wasm-opt -O1 (npm's binaryen, which
# install-prereqs.sh puts under .tools/binaryen; trunk picks it up from PATH), then every text
# and wasm file precompressed beside itself (.gz by gzip -9, .br by brotli -q 11), which
# `volt serve` sends by Accept-Encoding. Without --release: the dev profile, uncompressed (the
# quick build while working on the app).
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PWD/.tools/binaryen/node_modules/.bin:$PATH"

release=false
dist=dist
while [ $# -gt 0 ]; do
  case "$1" in
    --release) release=true ;;
    --dist) dist="${2:?--dist needs a directory}"; shift ;;
    *) echo "build-web: unknown option $1 (use --release, --dist DIR)" >&2; exit 2 ;;
  esac
  shift
done

if ! $release; then
  exec trunk --config trunk.toml build --offline --dist "$dist"
fi
if ! command -v wasm-opt >/dev/null; then
  echo "build-web: wasm-opt is missing: run bash scripts/install-prereqs.sh" >&2
  exit 2
fi
trunk --config trunk.toml build --offline --release --dist "$dist"
for file in "$dist"/*.wasm "$dist"/*.js "$dist"/*.html "$dist"/*.css; do
  [ -f "$file" ] || continue
  gzip -9 -k -f -n "$file"
  if command -v brotli >/dev/null; then
    brotli -q 11 -k -f "$file"
  fi
done
wasm=$(ls "$dist"/*.wasm)
printf 'build-web: %s: %s bytes, gzip %s, brotli %s\n' "$wasm" "$(stat -c %s "$wasm")" \
  "$(stat -c %s "$wasm.gz")" "$(stat -c %s "$wasm.br" 2>/dev/null || echo -)"
