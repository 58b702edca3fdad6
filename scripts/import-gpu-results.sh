#!/usr/bin/env bash
# Files what one scripts/gpu-run.sh call brought back (the device tool's
# files_at folder: log.txt, results.tar.gz) under docs/results/<card>/,
# the card named from nvidia-smi's line in the log, e.g. nvidia-h100-80gb-hbm3.
set -euo pipefail
from=${1:?usage: scripts/import-gpu-results.sh FILES_AT_DIR [LOG_NAME]}
# LOG_NAME (default run-log): the log is filed as LOG_NAME.txt, so the
# calls of one session (split parts) keep each its own.
name=${2:-run-log}
cd "$(dirname "$0")/.."
log="$from/log.txt"
[ -f "$log" ] || { echo "no log.txt in $from" >&2; exit 1; }
card=$(grep -A1 '^name, driver_version' "$log" | tail -1 | cut -d, -f1)
[ -n "$card" ] || { echo "$log: no nvidia-smi line naming the card" >&2; exit 1; }
slug=$(echo "$card" | tr 'A-Z' 'a-z' | tr -cs 'a-z0-9' '-' | sed 's/-$//')
dest=docs/results/$slug
rm -rf "/tmp/import-$slug" && mkdir -p "/tmp/import-$slug" "$dest"
tar xzf "$from/results.tar.gz" -C "/tmp/import-$slug"
cp -r "/tmp/import-$slug/results/." "$dest/"
cp "$log" "$dest/$name.txt"
echo "$dest"
