#!/usr/bin/env bash
# Installs every build, test and demo dependency of brickray from Debian 12 packages.
# Idempotent and fast when everything is present. Run as root (or via sudo).
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config git bc
  clang-format
  libopenvdb-dev libboost-iostreams-dev libtbb-dev libimath-dev libblosc-dev
  libvulkan-dev mesa-vulkan-drivers vulkan-tools vulkan-validationlayers
  glslang-tools glslang-dev spirv-tools
  libglm-dev libopenimageio-dev openimageio-tools
  libfmt-dev libcli11-dev nlohmann-json3-dev libgtest-dev libgmock-dev
  libnifti2-dev libteem-dev libgdcm-dev zlib1g-dev
  liblz4-dev libzstd-dev libxxhash-dev
  libglfw3-dev libimgui-dev libstb-dev xvfb xauth
  mricron-data ffmpeg fonts-dejavu-core
  python3-dev pybind11-dev libassimp-dev
  libopenmpi-dev openmpi-bin paraview-dev
  python3-numpy python3-nibabel python3-lz4 python3-xxhash python3-zstandard python3-blosc
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#PACKAGES[@]} packages present" >&2
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "setup: installing ${#missing[@]} packages: ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >&2
echo "setup: done" >&2
