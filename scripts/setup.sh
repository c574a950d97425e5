#!/usr/bin/env bash
# osop setup: installs every Debian package osop needs, configures and builds in Release,
# then runs the demo. Re-running is safe (apt-get and the build are incremental).
#   OSOP_SKIP_APT=1    skip the package installation (dependencies already present)
#   OSOP_SKIP_DEMO=1   build only
#   OSOP_BUILD_DIR=dir build directory (default: build)
set -euo pipefail
cd "$(dirname "$0")/.."

# One list, named in the README. Build tools; the Vulkan loader, headers and lavapipe
# (Mesa's CPU Vulkan driver); the shader compiler and validator; the validation layer
# (the tests run under it); the libraries; the test tools (gtest, and clang with its
# sanitizer and libFuzzer runtimes and llvm-symbolizer for the sanitizer pass); pybind11,
# numpy and pytest for the Python module and its tests.
PACKAGES=(
  build-essential cmake pkg-config
  libvulkan-dev vulkan-tools mesa-vulkan-drivers vulkan-validationlayers
  glslang-tools spirv-tools
  libeigen3-dev libopencv-dev libopencv-contrib-dev libtinygltf-dev libopenimageio-dev nlohmann-json3-dev libxxhash-dev libcli11-dev libnanoflann-dev libflatbuffers-dev
  libgtest-dev libgmock-dev
  pybind11-dev python3-dev python3-numpy python3-pytest
  clang libclang-rt-14-dev llvm-14
  libonnx-testdata
)

if [[ "${OSOP_SKIP_APT:-0}" != "1" ]]; then
  SUDO=""
  if [[ $(id -u) -ne 0 ]]; then
    command -v sudo >/dev/null || { echo "setup.sh: run as root or install sudo" >&2; exit 1; }
    SUDO="sudo"
  fi
  echo "== installing ${#PACKAGES[@]} Debian packages"
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get update -qq
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${PACKAGES[@]}"
fi

BUILD_DIR="${OSOP_BUILD_DIR:-build}"
echo "== configuring and building ($BUILD_DIR, Release)"
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release
cmake --build "$BUILD_DIR" -j"$(nproc)"

if [[ "${OSOP_SKIP_DEMO:-0}" != "1" ]]; then
  echo "== osop devices"
  "$BUILD_DIR/tools/osop" devices
  # The demo: a synthetic scene of the bundled object (assets/demo), its pose estimated by
  # the shipped networks (assets/weights) with and without depth, the error printed and
  # overlays written to osop-demo/.
  echo "== demo: osop demo"
  "$BUILD_DIR/tools/osop" demo --out osop-demo
  # The shader microbenchmarks, each verified against a CPU reference, beside Eigen/OpenCV.
  echo "== osop-bench"
  "$BUILD_DIR/tools/osop-bench"
fi
