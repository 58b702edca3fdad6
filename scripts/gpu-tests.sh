#!/usr/bin/env bash
# Only the t1 tests on the GPU machine, printing everything (device call:
# carry [".device", ".gl"], command `bash scripts/gpu-tests.sh [FILTER]`).
set -uo pipefail
cd "$(dirname "$0")/.."
. scripts/device-env.sh
timeout 100 .device/t1-tests --test-threads 1 --nocapture "$@" 2>&1 | grep -v XDG_RUNTIME_DIR
