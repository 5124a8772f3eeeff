#!/usr/bin/env bash
# The whole test suite, exactly as CI runs it (.ci/run calls this and nothing else):
# formatting, clippy (native and wasm32), the wasm rules (scripts/check-wasm-rules.sh), the
# workspace tests, volt-core's and volt-app's unit tests in headless Chromium (wasm-pack), the
# web build as users get it (release, wasm-opt,
# precompressed: scripts/build-web.sh --release), the label editor end to end in headless
# Chromium against `volt serve` (WebDriver; with the compressed size of the served bundle),
# and the desktop window under Xvfb. Installs what it needs first.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
export CARGO_TERM_COLOR=never
# CI builds from a clean clone: incremental caches would only cost time and disk.
export CARGO_INCREMENTAL=0

started=$(date +%s)
timings=()
step() {
  local name="$1"; shift
  local t0; t0=$(date +%s)
  printf '\n==== %s\n' "$name"
  "$@"
  timings+=("$(printf '%5ss  %s' "$(( $(date +%s) - t0 ))" "$name")")
}

step "install prerequisites" bash scripts/install-prereqs.sh --test
step "cargo fmt --check" cargo fmt --all --check
step "clippy (native)" cargo clippy --workspace --all-targets --locked -- -D warnings
# The real Franka's backend (libfranka-rs) is a feature: compiled and linted here, never run.
step "clippy (volt --features franka)" cargo clippy -p volt --features franka --locked -- -D warnings
step "clippy (wasm32)" cargo clippy --locked --target wasm32-unknown-unknown -p volt-core -p volt-app -p volt-render -p volt-web -- -D warnings
step "wasm rules (no I/O, threads, clock or native crates in core and app)" bash scripts/check-wasm-rules.sh
mkdir -p target
results=target/test-results.log
: > "$results"
# Runs a test command, keeping its "test result:" lines for the closing count.
counted() { "$@" 2>&1 | tee -a "$results"; }
step "cargo test" counted cargo test --workspace --locked
export CHROMEDRIVER; CHROMEDRIVER=$(command -v chromedriver)
step "volt-core tests in headless Chromium" counted wasm-pack test --headless --chrome --chromedriver "$CHROMEDRIVER" core
step "volt-app tests in headless Chromium" counted wasm-pack test --headless --chrome --chromedriver "$CHROMEDRIVER" app
step "web build (release, as users get it)" bash scripts/build-web.sh --release
step "label editor in headless Chromium (WebDriver), the bundle's size on the wire" counted cargo test --workspace --locked --test editor_browser -- --ignored
step "desktop app opens under Xvfb" bash scripts/desktop-smoke.sh

printf '\n==== timings\n'
printf '%s\n' "${timings[@]}"
printf '%5ss  total\n' "$(( $(date +%s) - started ))"
# The closing count over both runners (native and browser).
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     END { printf "tests: %d passed, %d failed\n", p, f }' "$results"
