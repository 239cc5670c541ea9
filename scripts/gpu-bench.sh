#!/usr/bin/env bash
# Every GPU figure in one run, on a machine with no network: installs the kit that `make gpu-kit`
# built here (gpu-kit/, carried with the working tree) into a virtualenv that keeps the
# machine's own numpy, Pillow, prometheus-client, httpx, tqdm and pytest, then runs
# scripts/gpu_bench.py, which checks that EGL is on the GPU (not llvmpipe), the golden scenes,
# bench render, finish, encode, frames, http (1, 2, 4 GL workers; 1 and 8 clients) and a
# 4096x4096 render, and writes gpu-bench.md and gpu-bench.json into $OUT. At most 8 minutes.
#   scripts/gpu-bench.sh [--allow-llvmpipe] [--quick] [--no-install] [--kit DIR]
#   --allow-llvmpipe  run on Mesa's software rasteriser (how the suite exercises every step)
#   --quick           one repetition of everything
#   --no-install      use $PYTHON (default python3) as it is, its packages already installed
set -euo pipefail
cd "$(dirname "$0")/.."

kit=gpu-kit
flags=()
install=1
while [[ $# -gt 0 ]]; do
  case "$1" in
    --allow-llvmpipe|--quick) flags+=("$1") ;;
    --no-install) install=0 ;;
    --kit) kit="$2"; shift ;;
    *) echo "gpu-bench: unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
out="${OUT:-out/gpu-bench}"
mkdir -p "$out"
python="${PYTHON:-python3}"
if [[ $install -eq 1 ]]; then
  if [[ ! -f "$kit/kit.json" ]]; then
    echo "gpu-bench: no kit at $kit (run make gpu-kit where there is a network)" >&2
    exit 2
  fi
  venv="${TMPDIR:-/tmp}/toonlit-gpu-venv"
  python3 -m venv --system-site-packages "$venv"
  "$venv/bin/python" -m pip install -q --no-index --find-links "$kit/wheels" toonlit
  python="$venv/bin/python"
  # what the kit left out, and which figures need it
  "$python" -c 'import json,sys; k=json.load(open(sys.argv[1])); [print(f"gpu-bench: the kit lacks {n}: {w}") for n, w in k["left_out"].items()]' "$kit/kit.json"
fi
# the goldens' shared models: beside the checkout, else the kit's copies
if [[ -z "${TOONLIT_SHARED:-}" && ! -d ../shared/assets && -d "$kit/assets" ]]; then
  export TOONLIT_SHARED="$PWD/$kit"
fi
timeout 480 "$python" scripts/gpu_bench.py --out "$out" ${flags[@]+"${flags[@]}"}
