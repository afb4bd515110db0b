#!/usr/bin/env bash
# Accuracy and speed of `mcoo run` on the synthetic presets (surround4,
# surround6, stereo; 300 frames, 640x480) and on KITTI 07 (monocular, when
# ../shared/data is present). Sequences are rendered once into CACHE.
#
# Usage: [CACHE=dir] [FRAMES=N] [SYNC=1] [LIVE=1] bench/slam_bench.sh [MCOO_BINARY]
# LIVE=1 adds `--live` (decoded images released at their timestamps, as from
# a 10 Hz rig; the line then shows the release-to-pose latency).
# Prints one line per sequence: frames, tracked, keyframes, ATE (and % of the
# path), scale error, frames/s, CPU seconds, peak memory, median stage times.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
binary="${1:-build/src/cli/mcoo}"
cache="${CACHE:-/tmp/mcoo_slam_bench}"
frames="${FRAMES:-300}"
sync_flag=()
[[ "${SYNC:-0}" == 1 ]] && sync_flag=(--sync)
[[ "${LIVE:-0}" == 1 ]] && sync_flag+=(--live)
mkdir -p "$cache"

run_one() {
  local name="$1" sequence="$2"
  local out="$cache/$name.run"
  mkdir -p "$out"
  /usr/bin/time -f "%U %S %M" -o "$out/time.txt" \
    "$binary" run --sequence "$sequence" --json "${sync_flag[@]}" \
    --trajectory "$out/trajectory.tum" > "$out/summary.json"
  read -r user sys max_kb < "$out/time.txt"
  python3 - "$name" "$out/summary.json" "$user" "$sys" "$max_kb" <<'PY'
import json, sys
name, path, user, sys_s, kb = sys.argv[1:]
s = json.load(open(path))
a = s.get("accuracy", {})
st = s["stages"]
def med(k): return st[k]["median_ms"] if k in st else float("nan")
print(f"{name:10s} frames {s['frames']:4d} tracked {s['tracked_frames']:4d} keyframes {s['keyframes']:4d} "
      f"ATE {a.get('ate_rmse_m', float('nan')):.3f} m ({a.get('ate_percent_of_path', float('nan')):.2f}% of "
      f"{a.get('path_length_m', float('nan')):.0f} m, {a.get('alignment', '-')}) scale err "
      f"{100 * a.get('scale_error', float('nan')):.2f}% | {s['frames_per_second']:.1f} frames/s, "
      f"{float(user) + float(sys_s):.0f} s CPU, {int(kb) // 1024} MB | median ms: features {med('features'):.1f} "
      f"pose {med('track_pose'):.1f} track {med('track_total'):.1f} map_points {med('map_points'):.1f} local_ba {med('local_ba'):.1f} "
      f"lost intervals {len(s['lost_intervals'])}"
      + (f" | live latency median {med('live_latency'):.1f} p95 {st['live_latency']['p95_ms']:.1f} ms"
         if 'live_latency' in st else ""))
PY
}

for preset in surround4 surround6 stereo; do
  sequence="$cache/$preset"
  if [[ ! -f "$sequence/synth.json" ]]; then
    "$binary" synth --out "$sequence" --rig "$preset" --frames "$frames" --no-perception > /dev/null
  fi
  run_one "$preset" "$sequence"
done
if [[ -d ../shared/data/kitti07_mono ]]; then
  run_one kitti07 ../shared/data/kitti07_mono
fi
