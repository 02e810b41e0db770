#!/usr/bin/env bash
# The README's pictures, made with the project's own commands: the rerun recording of a demo scene shown in
# rerun's web viewer, and the experiments report, both captured with headless Chromium (software WebGL). Needs
# `make demo` first (DEMO folder) and chromium. The web viewer's WebAssembly may not have loaded by the time of
# the capture on a loaded machine (the picture then shows rerun's splash logo): run the script again.
set -euo pipefail
cd "$(dirname "$0")/.."
DEMO=${DEMO:-data/demo}
OUT=docs/images
BIN=.venv/bin
mkdir -p "$OUT"
rrd=$(mktemp -d)/demo_static.rrd
$BIN/synth view "$DEMO/DemoStatic" --scene 0 --out "$rrd"
$BIN/rerun --serve-web --web-viewer-port 9090 --renderer webgl "$rrd" > /dev/null 2>&1 &
server=$!
trap 'kill $server 2>/dev/null || true' EXIT
sleep 15
chrome="chromium --headless --no-sandbox --hide-scrollbars"
$chrome --use-angle=swiftshader --enable-unsafe-swiftshader --ignore-gpu-blocklist --window-size=1400,900 \
    --virtual-time-budget=60000 --screenshot="$OUT/viewer.png" \
    "http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A9876%2Fproxy&renderer=webgl"
$BIN/python -m research.report results --out results/report
$chrome --disable-gpu --window-size=1280,1600 --screenshot="$OUT/report.png" "file://$PWD/results/report/index.html"
echo "wrote $OUT/viewer.png $OUT/report.png"
