#!/usr/bin/env bash
# Set up a fresh machine: Debian packages for the cross build, a venv, and the project.
set -euo pipefail
cd "$(dirname "$0")/.."

apt_pkgs="gcc-aarch64-linux-gnu libc6-dev-arm64-cross clang llvm qemu-user cmake binutils"
missing=""
for p in $apt_pkgs; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
if [ -n "$missing" ]; then
  if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
  echo "setup: installing Debian packages:$missing"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing >/dev/null
fi

if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
# torch is pinned to the 2.13.0 CPU build in pyproject.toml (an unpinned torch pulls a CUDA build).
.venv/bin/pip install -q --disable-pip-version-check -e '.[test]'
