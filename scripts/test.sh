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

# NVRTC (from PyPI) compiles every CUDA kernel in tests/cuda_kernels.rs
# without a GPU; cudarc finds it on the loader path. Where it could be
# installed or not, a missing NVRTC fails those tests here (this is CI's
# command); CLOTHBENCH_REQUIRE_NVRTC=0 lets them skip instead.
nvrtc_dir() { python3 -c 'import nvidia, os, glob; d=[os.path.dirname(p) for r in nvidia.__path__ for p in glob.glob(os.path.join(r, "*", "lib", "libnvrtc.so.*"))]; print(d[0] if d else "")' 2>/dev/null || true; }
if [ -z "$(nvrtc_dir)" ]; then
  python3 -m pip install -q 'nvidia-cuda-nvrtc>=13,<14' >/dev/null 2>&1 \
    || python3 -m pip install -q --break-system-packages 'nvidia-cuda-nvrtc>=13,<14' >/dev/null 2>&1 \
    || echo "note: could not install nvidia-cuda-nvrtc; the NVRTC tests will report themselves skipped" >&2
fi
if [ -n "$(nvrtc_dir)" ]; then
  export LD_LIBRARY_PATH="$(nvrtc_dir)${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
fi
export CLOTHBENCH_REQUIRE_NVRTC="${CLOTHBENCH_REQUIRE_NVRTC:-1}"

export WGPU_BACKEND="${WGPU_BACKEND:-vulkan}"
# Mesa warns on every device when this is unset; give it a private directory.
if [ -z "${XDG_RUNTIME_DIR:-}" ]; then
  export XDG_RUNTIME_DIR="/tmp/xdg-runtime-$(id -u)"
  mkdir -p "$XDG_RUNTIME_DIR" && chmod 700 "$XDG_RUNTIME_DIR"
fi
cargo test --release "$@"
