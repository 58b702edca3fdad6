#!/usr/bin/env bash
# A screenshot of a run's recording in the Rerun viewer, as the README shows
# it: the scene run to an .rrd, opened by the viewer (rerun-sdk 0.36.3's
# `rerun`, pip) under Xvfb on lavapipe, saved once loaded, then scaled to
# half size. Usage: scripts/screenshot.sh SCENE OUT.png [run options...]
# Needs: apt-get install xvfb xauth mesa-vulkan-drivers; pip install rerun-sdk==0.36.3.
# The 0.36.3 viewer panics after saving a screenshot ("Failed to take store
# hub"), so its exit status is not the script's: the PNG's presence is.
set -euo pipefail
cd "$(dirname "$0")/.."
scene=${1:?scene}
out=${2:?output png}
shift 2
tmp=$(mktemp -d /tmp/clothbench-shot.XXXXXX)
trap 'rm -rf "$tmp"' EXIT
cargo run --release --quiet -- run "$scene" --rrd "$tmp/run.rrd" "$@" > /dev/null
export WGPU_BACKEND=vulkan XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp/xdg-runtime-$(id -u)}
mkdir -p "$XDG_RUNTIME_DIR"
timeout 180 xvfb-run -a -s "-screen 0 1600x1000x24" rerun "$tmp/run.rrd" --screenshot-to "$tmp/shot.png" --window-size 1600x1000 > "$tmp/viewer.log" 2>&1 || true
if [ ! -s "$tmp/shot.png" ]; then
  echo "the viewer saved no screenshot; its log:" >&2
  tail -20 "$tmp/viewer.log" >&2
  exit 1
fi
python3 - "$tmp/shot.png" "$out" <<'PY'
import sys
from PIL import Image
im = Image.open(sys.argv[1])
im.convert("RGB").resize((im.width // 2, im.height // 2), Image.LANCZOS).save(sys.argv[2], optimize=True)
PY
echo "$out"
