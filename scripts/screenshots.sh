#!/usr/bin/env bash
# The README's pictures, made with the project's own commands: the rerun recording of a demo scene shown in
# rerun's web viewer, and the experiments report, both captured with headless Chromium (software WebGL). Needs
# `make demo` first (DEMO folder) and chromium. Nothing waits a fixed time: the script polls until the viewer's
# web server answers, and scripts/screenshot.py captures the page every few seconds until it has drawn (not the
# splash screen) and stopped changing; on a loaded machine with software WebGL that takes minutes.
set -euo pipefail
cd "$(dirname "$0")/.."
DEMO=${DEMO:-data/demo}
OUT=docs/images
BIN=.venv/bin
WEB_PORT=${WEB_PORT:-9090}
GRPC_PORT=${GRPC_PORT:-9876}
mkdir -p "$OUT"
rrd=$(mktemp -d)/demo_static.rrd
$BIN/synth view "$DEMO/DemoStatic" --scene 0 --out "$rrd"
$BIN/rerun --serve-web --web-viewer-port "$WEB_PORT" --port "$GRPC_PORT" --renderer webgl "$rrd" > /dev/null 2>&1 &
server=$!
trap 'kill $server 2>/dev/null || true' EXIT
for _ in $(seq 1 600); do  # up to 5 min for the server to answer
  if $BIN/python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:$WEB_PORT/', timeout=2)" \
      2>/dev/null; then break; fi
  kill -0 $server 2>/dev/null || { echo "rerun --serve-web exited" >&2; exit 1; }
  sleep 0.5
done
$BIN/python scripts/screenshot.py \
    "http://127.0.0.1:$WEB_PORT/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A$GRPC_PORT%2Fproxy&renderer=webgl" \
    "$OUT/viewer.png" --size 1400,900 --timeout "${TIMEOUT:-1200}"
$BIN/python -m research.report results --out results/report
$BIN/python scripts/screenshot.py "file://$PWD/results/report/index.html" "$OUT/report.png" --size 1280,1600 \
    --min-colours 0 --every 2
echo "wrote $OUT/viewer.png $OUT/report.png"
