#!/usr/bin/env bash
# Installs symflow's build and run-time dependencies from Debian 12 packages.
# Idempotent: packages already present are skipped; nothing is downloaded from elsewhere.
#   scripts/install_deps.sh               what building and testing symflow needs
#   scripts/install_deps.sh --sanitizers  also Clang, LLVM's OpenMP runtime (with Archer), the
#                                         sanitizer runtimes and libFuzzer, for the sanitizer and
#                                         fuzz phases of .ci/run (docs/testing.md)
set -euo pipefail
PKGS=(
  build-essential cmake pkg-config git
  libeigen3-dev libceres-dev libsuitesparse-dev libgoogle-glog-dev libgflags-dev
  libdnnl-dev libhdf5-dev
  libmujoco-dev libosmesa6-dev libbox2d-dev
  libboost-dev libcairo2-dev libgif-dev
  nlohmann-json3-dev libcli11-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  gnuplot-nox
  libopenmpi-dev openmpi-bin
)
if [ "${1:-}" = "--sanitizers" ]; then
  # clang (the unversioned name) and libfuzzer-14-dev: fuzz/run_short.sh, CI's fuzz phase.
  PKGS+=(clang clang-14 libclang-rt-14-dev libomp-14-dev llvm-14 libfuzzer-14-dev)
elif [ -n "${1:-}" ]; then
  echo "usage: $0 [--sanitizers]" >&2
  exit 2
fi
missing=()
for p in "${PKGS[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
echo "symflow: installing missing Debian packages: ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
