#!/usr/bin/env bash
# The end-to-end demo: small static and dynamic datasets -> simulated CosyPose-like estimates -> tracker ->
# BOP evaluation (recall and precision) -> overlay pictures and videos. Writes everything under ${DEMO:-data/demo}.
set -euo pipefail
cd "$(dirname "$0")/.."
export LP_NUM_THREADS=1
OUT=${DEMO:-data/demo}
BIN=.venv/bin
mkdir -p "$OUT"
step() { printf '\n== %s\n' "$*"; }

for kind in static dynamic; do
  name=$([ $kind = static ] && echo DemoStatic || echo DemoDynamic)
  step "generate $name"
  $BIN/synth generate demo_$kind --out "$OUT/$name" --workers 2
  $BIN/synth validate "$OUT/$name" --workers 2 --quiet
  step "measure $name (simulated CosyPose-like per-frame estimates)"
  $BIN/synth measure "$OUT/$name" --profile cosypose --out "$OUT/measurements" --quiet
done

step "track"
$BIN/tracker run "$OUT/DemoStatic" --detections "$OUT/measurements/cosypose_DemoStatic-test.csv" \
    --preset const-pose-recall --out "$OUT/tracked/constpose_DemoStatic-test.csv"
# the authors' precision-oriented thresholds: the tuned const-pose-precision needs more than these 2 s of a track
# before it outputs anything (its row would be all zero)
$BIN/tracker run "$OUT/DemoStatic" --detections "$OUT/measurements/cosypose_DemoStatic-test.csv" \
    --preset authors-const-pose-precision --out "$OUT/tracked/authorsconstposeprecise_DemoStatic-test.csv"
$BIN/tracker run "$OUT/DemoDynamic" --detections "$OUT/measurements/cosypose_DemoDynamic-test.csv" \
    --preset const-velocity-recall --out "$OUT/tracked/constvelocity_DemoDynamic-test.csv"

step "evaluate (BOP AR and precision over VSD, MSSD, MSPD; visib >= 0.05, every frame)"
$BIN/tracker eval "$OUT/DemoStatic" "$OUT/measurements/cosypose_DemoStatic-test.csv" \
    "$OUT/tracked/constpose_DemoStatic-test.csv" "$OUT/tracked/authorsconstposeprecise_DemoStatic-test.csv" \
    --breakdown none --out "$OUT/eval_static.json"
$BIN/tracker eval "$OUT/DemoDynamic" "$OUT/measurements/cosypose_DemoDynamic-test.csv" \
    "$OUT/tracked/constvelocity_DemoDynamic-test.csv" --breakdown none --out "$OUT/eval_dynamic.json"

step "pictures: per-frame estimates red, tracker green"
$BIN/tracker viz "$OUT/DemoStatic" --scene 0 --estimates "$OUT/measurements/cosypose_DemoStatic-test.csv" \
    --tracked "$OUT/tracked/constpose_DemoStatic-test.csv" --out "$OUT/pictures/static" --every 20
$BIN/tracker viz "$OUT/DemoDynamic" --scene 0 --estimates "$OUT/measurements/cosypose_DemoDynamic-test.csv" \
    --tracked "$OUT/tracked/constvelocity_DemoDynamic-test.csv" --out "$OUT/pictures/dynamic" --every 20
printf '\nDone: %s (pictures and videos in %s/pictures)\n' "$OUT" "$OUT"
