#!/usr/bin/env bash
# Makes sure the system libraries toonlit needs are present: EGL through libglvnd and Mesa
# (llvmpipe renders on the CPU when there is no GPU). Used by `make` and by docker/Dockerfile.
# Extra Debian packages can be asked for with TOONLIT_EXTRA_PACKAGES="pkg ...".
set -euo pipefail

packages=(libegl1 libegl-mesa0 libgl1-mesa-dri libgl1)
extra=(${TOONLIT_EXTRA_PACKAGES:-})

missing=()
if command -v dpkg-query >/dev/null 2>&1; then
  for p in "${packages[@]}" "${extra[@]}"; do
    status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
    [[ "$status" == "install ok installed" ]] || missing+=("$p")
  done
else
  for lib in libEGL.so.1 libEGL_mesa.so.0 libGL.so.1; do
    ldconfig -p 2>/dev/null | grep -q "$lib" || missing+=("$lib")
  done
fi

if [[ ${#missing[@]} -eq 0 ]]; then
  exit 0
fi

if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null 2>&1; then
  echo "setup: installing system packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}"
else
  echo "setup: missing system libraries: ${missing[*]}" >&2
  echo "setup: toonlit renders through EGL with Mesa; as root run:" >&2
  echo "  apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 ${extra[*]}" >&2
  exit 1
fi
