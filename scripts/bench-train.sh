#!/usr/bin/env bash
# Benchmark of policy training against PyTorch (issue 29; not part of the test suite). Builds
# the release `volt`, makes a venv with PyPI torch under .tools/torch, then runs the PyTorch
# reference of the same network (tests/benches/torch_train_reference.py) and `volt train`
# alternately, RUNS runs each, for each preset: the same shapes (obs 8, action 8, To 2, future
# actions 4, batch 64, float32, dropout on) on 2 threads. volt's figure is its training
# report's samples/s: whole steps (window assembly from the bundled demos, noise, forward,
# loss, backward, AdamW, EMA). Prints every run, the medians and volt / PyTorch; the
# parameter counts of both sides must be equal.
#
#   bash scripts/bench-train.sh [--runs 3] [--presets "cpu paper"] [--backend auto|fused|burn]
#                               [--json FILE]
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"

runs=3
presets="cpu paper"
backend=auto
json=""
while [ $# -gt 0 ]; do
  case "$1" in
    --runs) runs=$2; shift 2 ;;
    --presets) presets=$2; shift 2 ;;
    --backend) backend=$2; shift 2 ;;
    --json) json=$2; shift 2 ;;
    *) echo "bench-train.sh: unknown argument $1 (see the header of $0)" >&2; exit 2 ;;
  esac
done

cargo build --locked --release -p volt --bin volt
venv=.tools/torch
if ! "$venv/bin/python" -c "import torch" 2>/dev/null; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet "torch==2.10.*"
fi

# Two threads on both sides: rayon's pool for volt, torch.set_num_threads(2) in the reference.
export RAYON_NUM_THREADS=2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
records=$work/records.jsonl
for preset in $presets; do
  case "$preset" in
    cpu) steps=150 ;;
    paper) steps=30 ;;
    *) echo "bench-train.sh: unknown preset $preset (cpu or paper)" >&2; exit 2 ;;
  esac
  for run in $(seq "$runs"); do
    "$venv/bin/python" tests/benches/torch_train_reference.py --preset "$preset" --steps "$steps" --threads 2 --json \
      | python3 -c 'import json,sys; r=json.load(sys.stdin); print(json.dumps(dict(side="pytorch", preset=r["preset"], run='"$run"', parameters=r["parameters"], samples_per_s=r["samples_per_s"], backend="torch " + r["torch"])))' \
      >>"$records"
    target/release/volt train assets/demos/sim --task push-cup --preset "$preset" --cameras none --steps "$steps" \
        --backend "$backend" --out "$work/run" --json --quiet \
      | python3 -c 'import json,sys; r=json.load(sys.stdin); print(json.dumps(dict(side="volt", preset="'"$preset"'", run='"$run"', parameters=r["parameters"], samples_per_s=r["samples_per_second"], backend=r["backend"])))' \
      >>"$records"
    tail -n 2 "$records"
  done
done

python3 - "$records" "$json" <<'PY'
import json, statistics, sys
records = [json.loads(line) for line in open(sys.argv[1])]
rows, failed = [], False
print(f"\n{'preset':6}  {'volt samples/s':>22}  {'PyTorch samples/s':>22}  volt/PyTorch  parameters")
for preset in dict.fromkeys(r["preset"] for r in records):
    side = lambda s: [r for r in records if r["preset"] == preset and r["side"] == s]
    volt, torch = side("volt"), side("pytorch")
    v = statistics.median(r["samples_per_s"] for r in volt)
    t = statistics.median(r["samples_per_s"] for r in torch)
    params = {r["parameters"] for r in volt + torch}
    if len(params) != 1:
        failed = True
        print(f"{preset}: parameter counts differ: {sorted(params)}", file=sys.stderr)
    runs = lambda rs: ", ".join(f"{r['samples_per_s']:.0f}" for r in rs)
    print(f"{preset:6}  {runs(volt):>22}  {runs(torch):>22}  {v / t:12.2f}  {'/'.join(map(str, sorted(params)))}")
    rows.append(dict(preset=preset, volt=volt, pytorch=torch, volt_median=v, pytorch_median=t, ratio=v / t))
if sys.argv[2]:
    json.dump(rows, open(sys.argv[2], "w"), indent=1)
sys.exit(1 if failed else 0)
PY
