#!/usr/bin/env bash
# Regenerate docs/rerun_layout.png: the default Rerun layout, rendered by the real native viewer.
#
#   bash scripts/screenshot.sh            (from the repository root, after `make test` or `make run`)
#
# Needs Debian's xvfb, xdotool and mesa-vulkan-drivers (software Vulkan):
#   apt-get install -y xvfb xdotool mesa-vulkan-drivers
# The recording is 2 s of Example II-B at the paper's operating point, written block by block
# as the node does (so the spectra and the gear view update along the run).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
OUT=docs/rerun_layout.png
TMP=$(mktemp -d)
trap 'kill "${XVFB_PID:-0}" 2>/dev/null || true; rm -rf "$TMP"' EXIT
mkdir -p docs
"$PY" -m geardyn_ros simulate --example example_ii_b --duration 2 --out "$TMP/run.mcap" --rerun "$TMP/run.rrd" >/dev/null
DISPLAY_NUM=:$(( 90 + RANDOM % 100 ))
Xvfb "$DISPLAY_NUM" -screen 0 1400x900x24 >/dev/null 2>&1 &
XVFB_PID=$!
sleep 1
DISPLAY=$DISPLAY_NUM xdotool mousemove 1399 899   # the pointer out of the way (no hover tooltips)
DISPLAY=$DISPLAY_NUM .venv/bin/rerun "$TMP/run.rrd" --screenshot-to "$OUT" --window-size 1400x900 >/dev/null 2>&1
"$PY" - "$OUT" <<'EOF'
import sys
from PIL import Image
path = sys.argv[1]
Image.open(path).convert("RGB").resize((1400, 900), Image.LANCZOS).save(path, optimize=True)
EOF
echo "wrote $OUT"
