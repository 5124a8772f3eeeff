#!/usr/bin/env bash
# Benchmark of `volt resample` MCAP → MCAP at ×1 on a generated recording of SIZE_MB (default
# 1100): three JPEG cameras of about 40 KB a frame, joint states and commands at 20 Hz, zstd
# chunks. Prints its throughput beside `cp` of the same file and single-core `zstd -3` of it
# (warm page cache for all), and volt's peak RSS. Not part of the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
size_mb=${1:-1100}
dir=target/bench-resample
mkdir -p "$dir"
cargo build --release -p volt --bin volt --example make_recording
volt=target/release/volt
input=$dir/recording_${size_mb}MB.mcap
if [ ! -f "$input" ]; then
  target/release/examples/make_recording "$input" "$size_mb"
fi
bytes=$(stat -c %s "$input")
rm -rf "$dir/labels" "$dir/out" "$dir/copy.mcap"
"$volt" label "$input" --method uniform --out "$dir/labels" >/dev/null 2>&1
cat "$input" > /dev/null # warm the page cache

seconds() { local t0 t1; t0=$(date +%s.%N); "$@"; t1=$(date +%s.%N); echo "$t1 - $t0" | bc -l; }
mbps() { echo "scale=1; $bytes / 1000000 / $1" | bc -l; }

cp_s=$(seconds cp "$input" "$dir/copy.mcap"); rm -f "$dir/copy.mcap"
cp_s=$(seconds cp "$input" "$dir/copy.mcap"); rm -f "$dir/copy.mcap"
zstd_s=$(seconds sh -c "zstd -3 -T1 -q -c '$input' > /dev/null")
/usr/bin/time -f '%e %M' -o "$dir/volt.time" "$volt" resample "$input" --labels "$dir/labels" \
  --rates speed-up=1,maintain-speed=1 --out "$dir/out" --force >/dev/null 2>&1
read -r volt_s volt_kb < "$dir/volt.time"
out_bytes=$(stat -c %s "$dir/out/$(basename "$input")")
printf 'input: %s bytes (%s)\n' "$bytes" "$input"
printf '%-28s %8.2f s  %8s MB/s\n' "cp" "$cp_s" "$(mbps "$cp_s")"
printf '%-28s %8.2f s  %8s MB/s\n' "zstd -3 -T1 (one core)" "$zstd_s" "$(mbps "$zstd_s")"
printf '%-28s %8.2f s  %8s MB/s  peak RSS %s MB  output %s bytes\n' "volt resample x1" "$volt_s" "$(mbps "$volt_s")" "$((volt_kb / 1024))" "$out_bytes"
