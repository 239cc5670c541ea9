#!/usr/bin/env bash
# Makes sure the system libraries toonlit needs are present: EGL through libglvnd and Mesa
# (llvmpipe renders on the CPU when there is no GPU). Used by `make` and by docker/Dockerfile.
# TOONLIT_OPTIONAL_PACKAGES="pkg ..." names packages that are installed when possible (root
# with apt-get) and only reported otherwise: the browser tests' Chromium, for example.
set -euo pipefail

required=(libegl1 libegl-mesa0 libgl1-mesa-dri libgl1)
read -r -a optional <<< "${TOONLIT_OPTIONAL_PACKAGES:-}"

missing_of() {
  local out=()
  for p in "$@"; do
    if command -v dpkg-query >/dev/null 2>&1; then
      status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
      [[ "$status" == "install ok installed" ]] || out+=("$p")
    fi
  done
  echo "${out[@]:-}"
}

if ! command -v dpkg-query >/dev/null 2>&1; then
  # not Debian: check the libraries themselves
  for lib in libEGL.so.1 libEGL_mesa.so.0 libGL.so.1; do
    if ! ldconfig -p 2>/dev/null | grep -q "$lib"; then
      echo "setup: $lib is missing; install your distribution's EGL and Mesa packages" >&2
      exit 1
    fi
  done
  exit 0
fi

read -r -a missing <<< "$(missing_of "${required[@]}")"
read -r -a missing_optional <<< "$(missing_of "${optional[@]}")"
all=("${missing[@]}" "${missing_optional[@]}")
[[ ${#all[@]} -eq 0 ]] && exit 0

if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null 2>&1; then
  echo "setup: installing system packages: ${all[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${all[@]}" >/dev/null
  exit 0
fi

if [[ ${#missing_optional[@]} -gt 0 ]]; then
  echo "setup: optional packages missing (their tests will skip): ${missing_optional[*]}" >&2
fi
if [[ ${#missing[@]} -gt 0 ]]; then
  echo "setup: missing system libraries: ${missing[*]}" >&2
  echo "setup: toonlit renders through EGL with Mesa; as root run:" >&2
  echo "  apt-get install ${required[*]}" >&2
  exit 1
fi
