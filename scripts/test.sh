#!/usr/bin/env bash
# The test command: installs what the tests need on a fresh machine (when
# missing and run as root), then runs the whole suite in the release profile
# shared with `cargo run --release`.
set -euo pipefail
cd "$(dirname "$0")/.."

need_apt=()
# Mesa's lavapipe gives wgpu a Vulkan device without a GPU.
ldconfig -p 2>/dev/null | grep -q 'libvulkan.so.1' || need_apt+=(libvulkan1)
ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 || need_apt+=(mesa-vulkan-drivers)
# build.rs compiles the CUDA kernels' header for the CPU (tests/cuda_arithmetic.rs).
command -v c++ >/dev/null 2>&1 || need_apt+=(g++)
# pip installs NVRTC and the recording readers below.
command -v python3 >/dev/null 2>&1 || need_apt+=(python3)
# The sweep tests find and signal job processes (pgrep, kill).
command -v pgrep >/dev/null 2>&1 || need_apt+=(procps)
python3 -m pip --version >/dev/null 2>&1 || need_apt+=(python3-pip)
if [ ${#need_apt[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_apt[@]}" >/dev/null
  else
    echo "note: missing ${need_apt[*]} (run as root to install); GPU-API tests will report themselves skipped" >&2
  fi
fi

# Readers the recording tests check files with.
# tests/tools/check_mcap.py needs mcap and mcap_protobuf; `rerun rrd verify` the rerun CLI.
if ! python3 -c 'import rerun, mcap, mcap_protobuf' >/dev/null 2>&1 || ! command -v rerun >/dev/null 2>&1; then
  pkgs=('rerun-sdk==0.36.3' 'mcap>=1.2' 'mcap-protobuf-support' 'zstandard')
  # Debian's system Python refuses plain pip installs (PEP 668): retry past that.
  python3 -m pip install -q "${pkgs[@]}" >/dev/null 2>&1 \
    || python3 -m pip install -q --break-system-packages "${pkgs[@]}" >/dev/null 2>&1 \
    || echo "note: could not install rerun-sdk/mcap/mcap-protobuf-support; external-reader checks will report themselves skipped" >&2
fi

# Ray for the sweep's Ray executor (tests/sweep.rs runs a sweep on a local
# Ray instance). Where it installs, its absence later fails that test.
if ! python3 -c 'import ray' >/dev/null 2>&1; then
  python3 -m pip install -q 'ray[default]>=2.40' >/dev/null 2>&1 \
    || python3 -m pip install -q --break-system-packages 'ray[default]>=2.40' >/dev/null 2>&1 \
    || echo "note: could not install ray; the Ray sweep test will report itself skipped" >&2
fi
python3 -c 'import ray' >/dev/null 2>&1 && export CLOTHBENCH_EXPECT_RAY="${CLOTHBENCH_EXPECT_RAY:-1}"

# NVRTC (from PyPI) compiles every CUDA kernel in tests/cuda_kernels.rs
# without a GPU; cudarc finds it on the loader path. Pinned to the GPU
# machine's toolkit (CUDA 13.0.88): a newer NVRTC accepted what 13.0 refuses
# (a lambda at kernel scope), so CI must compile with the one the GPU has.
# It goes to its own folder under target/ (kept between runs, apart from any
# other NVRTC the machine has). Where it could be installed or not, a
# missing NVRTC fails those tests here (this is CI's command);
# CLOTHBENCH_REQUIRE_NVRTC=0 lets them skip instead.
NVRTC_VERSION=13.0.88
nvrtc_home="$PWD/target/nvrtc-$NVRTC_VERSION"
nvrtc_lib="$nvrtc_home/nvidia/cu13/lib"
if [ ! -e "$nvrtc_lib/libnvrtc.so.13" ]; then
  python3 -m pip install -q --no-deps --target "$nvrtc_home" "nvidia-cuda-nvrtc==$NVRTC_VERSION" >/dev/null 2>&1 \
    || python3 -m pip install -q --no-deps --break-system-packages --target "$nvrtc_home" "nvidia-cuda-nvrtc==$NVRTC_VERSION" >/dev/null 2>&1 \
    || echo "note: could not install nvidia-cuda-nvrtc==$NVRTC_VERSION; the NVRTC tests will report themselves skipped" >&2
fi
if [ -e "$nvrtc_lib/libnvrtc.so.13" ]; then
  export LD_LIBRARY_PATH="$nvrtc_lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
  # tests/cuda_kernels.rs checks that the NVRTC it loaded is this one.
  export CLOTHBENCH_EXPECT_NVRTC="${NVRTC_VERSION%.*}"
fi
export CLOTHBENCH_REQUIRE_NVRTC="${CLOTHBENCH_REQUIRE_NVRTC:-1}"

export WGPU_BACKEND="${WGPU_BACKEND:-vulkan}"
# Mesa warns on every device when this is unset; give it a private directory.
if [ -z "${XDG_RUNTIME_DIR:-}" ]; then
  export XDG_RUNTIME_DIR="/tmp/xdg-runtime-$(id -u)"
  mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
fi
# CLOTHBENCH_TEST_TIMES=FILE: the same suite, each test binary run by
# itself in turn (its own test threads) with libtest's per-test times
# (`--report-time`, unstable: RUSTC_BOOTSTRAP set for the binaries only, so
# nothing is rebuilt), the slowest tests and each binary's total written to
# FILE as Markdown (scripts/test_times.py); arguments go to every binary
# (`-- --ignored` is `--ignored` here).
if [ -n "${CLOTHBENCH_TEST_TIMES:-}" ]; then
  bins=$(cargo test --release --no-run --message-format=json | python3 -c '
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["profile"]["test"]:
        print(m["target"]["name"], m["executable"])')
  events=target/test-times.jsonl
  : > "$events"
  status=0
  while read -r name bin; do
    start=$(date +%s%N)
    RUSTC_BOOTSTRAP=1 "$bin" -Z unstable-options --report-time --format json "$@" | python3 -c '
import json, sys
for line in sys.stdin:
    try:
        e = json.loads(line)
    except ValueError:
        continue
    e["binary"] = sys.argv[1]
    print(json.dumps(e))' "$name" >> "$events" || status=1
    echo "{\"binary\": \"$name\", \"type\": \"binary\", \"wall_ms\": $(( ($(date +%s%N) - start) / 1000000 ))}" >> "$events"
  done <<< "$bins"
  python3 scripts/test_times.py "$events" > "$CLOTHBENCH_TEST_TIMES"
  exit $status
fi
cargo test --release "$@"
