#!/usr/bin/env bash
# The wasm rules, checked (scripts/test.sh runs this after clippy): volt-core is pure logic
# and volt-app knows no files or network, so both build for wasm32 and run in the browser.
#   1. core's sources do no I/O, spawn no threads, read no clock, process or environment;
#      the app's do no file, thread, network or process calls and take time from web-time.
#   2. core's direct dependencies are the ones listed here (each builds for wasm32 and does
#      no I/O): a new one is added to this list on purpose, in review.
#   3. nothing native-only (async runtimes, HTTP, dataset formats, ONNX Runtime, burn) is
#      anywhere in core's or the app's dependency tree for wasm32.
set -euo pipefail
cd "$(dirname "$0")/.."

failed=0
fail() { printf 'wasm rule broken: %s\n' "$1"; failed=1; }

forbidden_in() {
  local folder="$1" pattern="$2" hits
  hits=$(grep -rnE "$pattern" "$folder" --include='*.rs' || true)
  if [ -n "$hits" ]; then
    fail "$folder uses what it may not ($pattern):"
    printf '%s\n' "$hits"
  fi
}
forbidden_in core/src 'std::(fs|thread|time|net|process|env)\b|\btokio\b|\b(Instant|SystemTime)\b'
forbidden_in app/src 'std::(fs|thread|net|process)\b|\btokio\b|std::time::(Instant|SystemTime)'

core_allowed="fastrand hdbscan json5 nalgebra rapier3d rapier3d-urdf serde serde_json sha2 thiserror"
core_direct=$(cargo tree --locked -p volt-core -e normal --depth 1 --prefix none --target wasm32-unknown-unknown \
  | tail -n +2 | awk '{print $1}' | sort -u)
for dependency in $core_direct; do
  case " $core_allowed " in
    *" $dependency "*) ;;
    *) fail "volt-core depends on $dependency, which is not in scripts/check-wasm-rules.sh's list (core_allowed); keep I/O out of core, or add it there if it is pure and builds for wasm32" ;;
  esac
done

native_only='^(tokio|mio|socket2|hyper|reqwest|axum|tower-http|mcap|hdf5-metno|hdf5-metno-sys|parquet|arrow-array|ort|ort-sys|burn|libfranka-rs|volt-datasets|volt-policy|volt-vlm|volt-files|volt)$'
for crate in volt-core volt-app; do
  hits=$(cargo tree --locked -p "$crate" -e normal --prefix none --target wasm32-unknown-unknown \
    | awk '{print $1}' | sort -u | grep -E "$native_only" || true)
  if [ -n "$hits" ]; then
    fail "$crate's dependency tree for wasm32 holds native-only crates: $(echo $hits)"
  fi
done

if [ "$failed" -ne 0 ]; then
  exit 1
fi
echo "wasm rules hold: volt-core and volt-app use no native-only code or crates"
