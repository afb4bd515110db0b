#!/usr/bin/env bash
# The demo: runs what mcoo can do end to end on the embedded default.
# (Until the synthetic world and SLAM land, that is the built-in surround4 rig.)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
MCOO=${1:-build/src/cli/mcoo}
OUT=maps/demo
mkdir -p "$OUT"
"$MCOO" --version
echo
"$MCOO" rig preset surround4 --out "$OUT/rig.yaml"
"$MCOO" rig check --rig "$OUT/rig.yaml"
echo
echo "A point 5 m ahead, 1 m left, seen by the front camera; back through the pixel:"
"$MCOO" rig project --rig "$OUT/rig.yaml" --camera front --point=1,0.5,5
"$MCOO" rig unproject --rig "$OUT/rig.yaml" --camera front --pixel 420,300
echo
echo "A point behind the front camera's image plane (110 degrees off-axis):"
"$MCOO" rig project --rig "$OUT/rig.yaml" --camera front --point=-2.75,0,-1
