#!/usr/bin/env bash
# Installs the Debian 12 packages mcoo needs, skipping those already present.
# Idempotent; needs root (or sudo) only when something is missing.
set -euo pipefail

PACKAGES=(
  build-essential cmake pkg-config git
  libeigen3-dev
  libopencv-dev libopencv-contrib-dev
  libceres-dev libopengv-dev
  libyaml-cpp-dev
  nlohmann-json3-dev
  libcli11-dev
  libspdlog-dev libfmt-dev
  libgtest-dev libgmock-dev
  librocksdb-dev libflann-dev liboctomap-dev libtinygltf-dev
  libhnswlib-dev libfaiss-dev
  libcpp-httplib-dev
  iproute2
  chromium
)
# Node.js and npm for web/ (three.js, the browser test). A Node.js that is
# already there is kept (Debian's npm package conflicts with a vendor's
# nodejs that bundles npm); Debian 12's nodejs is 18.x, which web/ supports.
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
  PACKAGES+=(nodejs npm)
fi

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "[deps] all ${#PACKAGES[@]} packages present"
  exit 0
fi

echo "[deps] installing: ${missing[*]}"
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then SUDO="sudo"; else
    echo "[deps] error: missing packages and not root (no sudo): ${missing[*]}" >&2
    exit 1
  fi
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "[deps] done"
