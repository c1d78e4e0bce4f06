#!/usr/bin/env bash
# Set up a fresh Debian 12 machine for den and build it: apt packages (only what is missing), configure, build.
# Usage: bash scripts/setup.sh [build-dir]   (default: build)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${1:-build}

PACKAGES=(build-essential cmake ninja-build libtorch-dev libopenblas0-pthread libgtest-dev libcli11-dev
          nlohmann-json3-dev pkg-config libpng-dev libopenexr-dev libmatio-dev libtinygltf-dev libembree-dev
          gnuplot-nox chromium clang libclang-rt-14-dev libgloo-dev python3-torch iproute2)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
# Node and npm for examples/viewer (the glTF Validator and three.js; the browser test): Debian's packages unless a
# node is already there (e.g. NodeSource's nodejs, which ships npm and conflicts with Debian's npm package).
command -v node > /dev/null 2>&1 || missing+=(nodejs)
command -v npm > /dev/null 2>&1 || missing+=(npm)
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  echo "setup: installing ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# The viewer's pinned node modules: installed from package-lock.json when missing or when the lock file changed
# since the last install (a copy of it is kept in node_modules as the stamp).
VIEWER=examples/viewer
if ! cmp -s "$VIEWER/package-lock.json" "$VIEWER/node_modules/.den-package-lock.json"; then
  echo "setup: npm ci in $VIEWER"
  npm ci --prefix "$VIEWER" --no-audit --no-fund
  cp "$VIEWER/package-lock.json" "$VIEWER/node_modules/.den-package-lock.json"
fi

cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build "$BUILD_DIR" -j2
