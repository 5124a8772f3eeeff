#!/usr/bin/env bash
# The main job on the bundled data: check, show and plan the bundled example labels, repair
# the bundled sample VLM reply, label the bundled demos (a ROS 2 MCAP recording and a LeRobot
# v3.0 dataset) with SAIL and resample them by those labels, look at the bundled simulated
# demos (camera frames, SAIL against the ground truth, a sped-up replay), record fresh
# tower-transfer demos and replay them in physics as recorded, at uniform ×4 and resampled by
# SAIL's and by the ground-truth labels, then build the browser app and serve it at http://127.0.0.1:8080
# (Ctrl-C stops it). --no-serve stops after the build.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"

serve=true
for arg in "$@"; do
  case "$arg" in
    --no-serve) serve=false ;;
    *) echo "demo: unknown option $arg (use --no-serve)" >&2; exit 2 ;;
  esac
done

bash scripts/install-prereqs.sh
cargo build --locked -p volt
volt=target/debug/volt
labels=assets/labels/example/pick_place_demo.labels.json
reply=assets/labels/example/pick_place_demo.reply.txt
out=target/demo
mkdir -p "$out"

run() { printf '\n$ %s\n' "$*"; "$@"; }
run "$volt" labels check "$labels"
run "$volt" labels show "$labels"
# The sample reply needs repairs (exit 1): they are printed, and --fix writes the result.
run "$volt" labels check "$reply" --fps 20 --frames 560 --fix "$out/pick_place_demo.labels.json" || [ $? -eq 1 ]
run "$volt" plan --labels "$labels" --rates speed-up=4,maintain-speed=2 --ramp 1

# The demo datasets: label with SAIL, resample by the labels, look at the result.
for dataset in tests/fixtures/datasets/ros2_fr3.mcap tests/fixtures/datasets/lerobot_v30; do
  name=$(basename "$dataset" .mcap)
  run "$volt" info "$dataset"
  run "$volt" label "$dataset" --method sail --out "$out/$name.sail" --force
  run "$volt" resample "$dataset" --labels "$out/$name.sail" --rates speed-up=4,maintain-speed=2 --out "$out/$name.fast" --force
  run "$volt" info "$out/$name.fast"
done

# The bundled simulated demos (assets/demos/sim: four tasks with front and wrist cameras):
# a camera's frames, SAIL's labels against the ground truth, replays in physics.
bundled=assets/demos/sim
run "$volt" info "$bundled"
run "$volt" frames "$bundled" --episode tower-transfer-0000 --camera front --fps 1 --out "$out/tower_front" --force
run "$volt" label "$bundled" --method sail --out "$out/bundled.sail" --force
run "$volt" labels compare "$out/bundled.sail" "$bundled/ground_truth"
run "$volt" sim replay "$bundled" --labels "$bundled/ground_truth" --rates speed-up=4,maintain-speed=2

# Fresh human-paced demos, then what acceleration does to them.
sim="$out/sim_tower"
run "$volt" sim demos --task tower-transfer --n 3 --seed 0 --no-cameras --out "$sim" --force
run "$volt" sim replay "$sim"
run "$volt" sim replay "$sim" --uniform 4
run "$volt" label "$sim" --method sail --out "$out/sim_tower.sail" --force
run "$volt" labels compare "$out/sim_tower.sail" "$sim/ground_truth"
run "$volt" sim replay "$sim" --labels "$out/sim_tower.sail" --rates speed-up=4,maintain-speed=2
run "$volt" sim replay "$sim" --labels "$sim/ground_truth" --rates speed-up=4,maintain-speed=2

run trunk --config trunk.toml build --offline
if $serve; then
  echo
  echo "Serving the label editor at http://127.0.0.1:8080 (Ctrl-C to stop)"
  exec trunk --config trunk.toml serve --offline
fi
