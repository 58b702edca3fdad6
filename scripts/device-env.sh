# The GPU machine's Vulkan/EGL set-up for the carried binaries (sourced by
# scripts/gpu-run.sh and scripts/gpu-tests.sh).
if ! ldconfig -p | grep -q libvulkan.so.1; then
  for f in .gl/*.deb; do dpkg -x "$f" /; done
  ldconfig
fi
for icd in /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json /usr/share/vulkan/icd.d/nvidia_icd.json /etc/vulkan/icd.d/nvidia_icd.json; do
  if [ -f "$icd" ]; then export VK_DRIVER_FILES="$icd"; break; fi
done
[ -f /usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json ] && export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
export WGPU_BACKEND=${WGPU_BACKEND:-vulkan} CLOTHBENCH_ROOT="$PWD" CLOTHBENCH_BIN="$PWD/.device/clothbench"
# Carried binaries travel gzipped (the 64 MiB carry): unpack once.
for z in .device/*.gz; do [ -e "$z" ] && gunzip -f "$z" && chmod +x "${z%.gz}"; done
