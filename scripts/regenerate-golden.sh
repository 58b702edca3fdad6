#!/usr/bin/env bash
# Regenerates the golden recordings in recordings/ (run after an intended
# change of the physics; commit the new files with the change).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release
B=target/release/clothbench
export CLOTHBENCH_REGENERATE_GOLDEN=1
$B run hang --steps 400 --record-every 10 --mcap recordings/hang.mcap >/dev/null
$B run drop-sphere --steps 300 --record-every 10 --rrd recordings/drop-sphere.rrd >/dev/null
$B run occlusion --collision image --steps 200 --record-every 10 --mcap recordings/occlusion-image.mcap >/dev/null
$B run self-fold --collision rays --steps 200 --record-every 20 --rrd recordings/self-fold-rays.rrd >/dev/null
ls -l recordings/
