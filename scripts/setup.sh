#!/usr/bin/env bash
# Sets toonlit up: system libraries (scripts/setup-system.sh), a Python 3.11+ virtualenv, and the
# project in it. The Makefile and docker/Dockerfile both install through this script.
#   scripts/setup.sh --dev       editable install with the test extras, into .venv (make)
#   VENV=/opt/toonlit/venv scripts/setup.sh     a plain install (the container image)
set -euo pipefail
cd "$(dirname "$0")/.."

dev=0
[[ "${1:-}" == "--dev" ]] && dev=1
venv="${VENV:-.venv}"

find_python() {
  for py in python3.11 python3.12 python3.13 python3; do
    if command -v "$py" >/dev/null 2>&1 && "$py" -c 'import sys, venv; assert sys.version_info >= (3, 11)' 2>/dev/null; then
      command -v "$py"
      return 0
    fi
  done
  return 1
}

python=$(find_python || true)
if [[ -z "$python" ]]; then
  if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing python3 and python3-venv"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends python3 python3-venv >/dev/null
    python=$(find_python)
  else
    echo "setup: toonlit needs Python 3.11 or newer with venv; none found" >&2
    exit 1
  fi
fi

bash scripts/setup-system.sh
"$python" -m venv "$venv"
pip=("$venv/bin/python" -m pip install -q --require-hashes --no-build-isolation)
# every package comes from a hash-checked lock (`make lock` writes them), so a fresh clone gets
# the versions CI ran, whatever is released next: first the installer and the build backends
# (which build toonlit, and meshoptimizer from its sdist, without fetching anything unpinned),
# then the runtime, as the image has it, then (--dev) the test and lint tools
"${pip[@]}" -r requirements-build.lock
"${pip[@]}" -r requirements.lock
if [[ $dev -eq 1 ]]; then
  "${pip[@]}" -r requirements-dev.lock
  "$venv/bin/python" -m pip install -q --no-deps --no-build-isolation -e .
else
  "$venv/bin/python" -m pip install -q --no-deps --no-build-isolation .
fi
echo "setup: toonlit installed in $venv"
