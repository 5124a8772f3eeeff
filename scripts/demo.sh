#!/usr/bin/env bash
# The main job on the bundled data: installs what it needs, builds `volt` and the browser app
# (the release build, shrunk and precompressed: scripts/build-web.sh --release), then runs
# `volt demo` — the bundled simulated demos labelled by SAIL (and by a VLM with
# --endpoint URL), compared with their ground-truth phases, resampled, replayed in physics
# (as recorded, uniform ×4, by each labelling), a report in volt-demo/report.md, and the label
# editor served at http://127.0.0.1:8080 until Ctrl-C. Options go to `volt demo` (--no-serve,
# --desktop, --generate, --endpoint URL, --out DIR, --port N; `volt demo --help` lists them).
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"

bash scripts/install-prereqs.sh
cargo build --locked -p volt
bash scripts/build-web.sh --release
exec target/debug/volt demo "$@"
