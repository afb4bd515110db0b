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
echo "Camera frames: x right, y down, z along the optical axis."
echo "A point 5 m in front of the front camera, 1 m right, 0.5 m down:"
"$MCOO" rig project --rig "$OUT/rig.yaml" --camera front --point=1,0.5,5
echo "The ray through pixel (420, 300) of the front camera:"
"$MCOO" rig unproject --rig "$OUT/rig.yaml" --camera front --pixel 420,300
echo "A point 98 degrees off the front camera's axis (behind its image plane) still projects:"
"$MCOO" rig project --rig "$OUT/rig.yaml" --camera front --point=2,0.3,-0.3
