#!/usr/bin/env bash
# The demo: runs what mcoo can do end to end on the embedded default, the
# synthetic surround-view sequence (surround4 MEI fisheye rig, 300 frames).
# Set MCOO_DEMO_FRAMES to render fewer frames.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
MCOO=${1:-build/src/cli/mcoo}
OUT=maps/demo
SEQUENCE="$OUT/sequence"
mkdir -p "$OUT"
"$MCOO" --version
echo
echo "== Rendering the synthetic town (images, perception, ground truth) to $SEQUENCE"
"$MCOO" synth --out "$SEQUENCE" --frames "${MCOO_DEMO_FRAMES:-300}"
echo
echo "== The rig it was rendered with"
"$MCOO" rig check --rig "$SEQUENCE"
echo
echo "== Through the front fisheye: a point 98 degrees off its axis still projects"
"$MCOO" rig project --rig "$SEQUENCE" --camera front --point=2,0.3,-0.3
"$MCOO" rig unproject --rig "$SEQUENCE" --camera front --pixel 620.73,284.68
echo
echo "== Ground truth against itself shifted by 10 cm (an ATE example)"
awk '!/^#/ && NF == 8 {printf "%s %.6f %s %s %s %s %s %s\n", $1, $2 + 0.1, $3, $4, $5, $6, $7, $8}' \
  "$SEQUENCE/groundtruth.tum" > "$OUT/shifted.tum"
"$MCOO" eval traj --gt "$SEQUENCE/groundtruth.tum" --est "$OUT/shifted.tum" --align none
echo
echo "SLAM on this sequence (mcoo run) lands with the SLAM core; see README.md."
