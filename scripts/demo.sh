#!/usr/bin/env bash
# The demo: runs what mcoo can do end to end on the embedded default, the
# synthetic surround-view sequence (surround4 MEI fisheye rig, 300 frames):
# render, check the rig, run SLAM, score it against the ground truth.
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
# Every detection also carries a 64-d embedding of the synthetic model,
# which the run fuses into one embedding per object.
"$MCOO" synth --out "$SEQUENCE" --frames "${MCOO_DEMO_FRAMES:-300}" \
  --detection-embeddings --embedding-dim 64
echo
echo "== The rig it was rendered with"
"$MCOO" rig check --rig "$SEQUENCE"
echo
echo "== Through the front fisheye: a point 98 degrees off its axis still projects"
"$MCOO" rig project --rig "$SEQUENCE" --camera front --point=2,0.3,-0.3
"$MCOO" rig unproject --rig "$SEQUENCE" --camera front --pixel 620.73,284.68
echo
echo "== SLAM over the sequence: trajectory, keyframes and map points, committed to $OUT/map"
rm -rf "$OUT/map"
"$MCOO" run --sequence "$SEQUENCE" --map "$OUT/map" --session demo \
  --trajectory "$OUT/trajectory.tum" --keyframes "$OUT/keyframes.tum" --profile
echo
echo "== The estimate against the ground truth (SE(3) alignment, ATE and RPE)"
"$MCOO" eval traj --gt "$SEQUENCE/groundtruth.tum" --est "$OUT/trajectory.tum" --align se3
echo
echo "== Its object landmarks against the ground-truth objects"
"$MCOO" eval objects --map "$OUT/map" --gt "$SEQUENCE/objects_gt.json"
echo
echo "== The map it wrote"
"$MCOO" info --map "$OUT/map"
echo
echo "== Which objects look like a car? (the class's vector in the synthetic embedding model)"
"$MCOO" synth --class-embedding car --embedding-dim 64 --out "$OUT/car.json"
"$MCOO" query --map "$OUT/map" --embedding "$OUT/car.json" --k 5
echo
echo "Browse it: $MCOO serve --map $OUT/map   (then open http://127.0.0.1:8080/)"
