#!/usr/bin/env bash
# Times `mcoo synth` on the default sequence (surround4, 640x480, 300 frames)
# and prints wall time, CPU time, frames per second, peak memory and size.
#
# Usage: [FRAMES=N] bench/synth_bench.sh [MCOO_BINARY] [extra mcoo synth options...]
# The speed target is "on 2 cores": pin with taskset -c 0,1 bench/synth_bench.sh
set -euo pipefail

binary="${1:-build/src/cli/mcoo}"
shift || true
frames="${FRAMES:-300}"
out="$(mktemp -d /tmp/mcoo_synth_bench.XXXXXX)"
trap 'rm -rf "$out"' EXIT

start=$(date +%s.%N)
/usr/bin/time -f "%U %S %M" -o "$out/time.txt" \
  "$binary" synth --out "$out/seq" --frames "$frames" --json "$@" > "$out/summary.json"
end=$(date +%s.%N)
read -r user sys max_kb < "$out/time.txt"
awk -v wall="$(echo "$end - $start" | bc -l)" -v user="$user" -v sys="$sys" -v kb="$max_kb" \
    -v frames="$frames" 'BEGIN {
  cpu = user + sys
  printf "mcoo synth: %d frames in %.1f s wall (%.2f frames/s), %.1f s CPU (%.0f%% of one core), max RSS %.0f MB\n",
         frames, wall, frames / wall, cpu, 100 * cpu / wall, kb / 1024
}'
printf 'output: %s\n' "$(du -sh "$out/seq" | cut -f1)"
