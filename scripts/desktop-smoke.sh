#!/usr/bin/env bash
# Opens `volt app` on the bundled simulated demos in a virtual X display (Xvfb; wgpu renders with Mesa's
# software Vulkan driver) and checks that the window stays up and draws: the screenshot must
# show the UI, not a blank screen. Saves it to target/desktop-smoke.png.
set -euo pipefail
cd "$(dirname "$0")/.."
volt=${1:-target/debug/volt}
[ -x "$volt" ] || { echo "desktop-smoke: $volt is missing; build it with cargo build -p volt" >&2; exit 2; }
mkdir -p target
runtime=$(mktemp -d)
chmod 700 "$runtime"
trap 'rm -rf "$runtime"' EXIT

XDG_RUNTIME_DIR="$runtime" xvfb-run -a -s "-screen 0 1280x800x24" bash -c '
  "$1" app assets/demos/sim --labels ground_truth=assets/demos/sim/ground_truth --human "$2/human" > target/desktop-smoke.log 2>&1 &
  app=$!
  sleep 15
  if ! kill -0 $app 2>/dev/null; then
    echo "desktop-smoke: volt app exited early:" >&2; cat target/desktop-smoke.log >&2; exit 1
  fi
  import -window root target/desktop-smoke.png
  kill $app
' _ "$volt" "$runtime"

colours=$(identify -format '%k' target/desktop-smoke.png)
if [ "$colours" -lt 20 ]; then
  echo "desktop-smoke: the window drew nothing (only $colours colours on screen)" >&2
  exit 1
fi
echo "desktop-smoke: volt app drew its window under Xvfb ($colours colours; screenshot: target/desktop-smoke.png)"
