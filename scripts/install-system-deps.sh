#!/usr/bin/env bash
# System libraries for headless MuJoCo rendering (Debian/Ubuntu), installed only when missing:
#   libegl1 + libegl-mesa0 + libgbm1   EGL (MUJOCO_GL=egl): an NVIDIA driver's EGL, or Mesa's llvmpipe on a CPU
#   libgl1 + libgl1-mesa-dri           OpenGL and Mesa's software rasteriser
#   libosmesa6                         OSMesa (MUJOCO_GL=osmesa), the fallback without EGL
# GLFW is not needed: nothing here opens a window. Safe to run repeatedly; quiet unless it installs.
set -euo pipefail

packages=(libegl1 libegl-mesa0 libgbm1 libgl1 libgl1-mesa-dri libosmesa6)

if ! command -v dpkg-query >/dev/null 2>&1 || ! command -v apt-get >/dev/null 2>&1; then
  echo "install-system-deps: not a Debian-like system (no dpkg/apt-get); install EGL or OSMesa yourself" >&2
  exit 0
fi

missing=()
for p in "${packages[@]}"; do
  if [ "$(dpkg-query -W -f='${db:Status-Status}' "$p" 2>/dev/null)" != "installed" ]; then
    missing+=("$p")
  fi
done
[ ${#missing[@]} -eq 0 ] && exit 0

sudo=""
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then
    sudo="sudo"
  else
    echo "install-system-deps: need root (or sudo) to install: ${missing[*]}" >&2
    exit 1
  fi
fi

echo "install-system-deps: installing ${missing[*]}"
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
if ! { $sudo env DEBIAN_FRONTEND=noninteractive apt-get update -qq &&
       $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"; } >"$log" 2>&1; then
  cat "$log" >&2
  echo "install-system-deps: apt-get failed" >&2
  exit 1
fi
