#!/usr/bin/env bash
# Every GPU figure in one run, on a machine with no network: installs the kit that `make gpu-kit`
# built here (gpu-kit/, carried with the working tree) into a folder on PYTHONPATH, beside the
# machine's own numpy, Pillow, prometheus-client, httpx, tqdm and pytest (whatever kind of
# environment its python3 is: that machine's is itself a virtualenv), makes sure EGL can load
# (the kit's libglvnd .debs where the GL library is missing; NVIDIA's vendor file where it
# exists), then runs scripts/gpu_bench.py, which prints the EGL devices and GL renderer, checks
# that EGL is on the GPU (not llvmpipe), the golden scenes, bench render, finish, encode, frames,
# http (1, 2, 4 GL workers; 1 and 8 clients) and a 4096x4096 render, and writes gpu-bench.md and
# gpu-bench.json into $OUT. At most 8 minutes.
#   scripts/gpu-bench.sh [--allow-llvmpipe] [--quick] [--no-install] [--kit DIR] [--kit-egl]
#   --allow-llvmpipe  run on Mesa's software rasteriser (how the suite exercises every step)
#   --quick           one repetition of everything
#   --no-install      use $PYTHON (default python3) as it is, its packages already installed
#   --kit-egl         load EGL from the kit's .debs even where the system has a loader
set -euo pipefail
cd "$(dirname "$0")/.."

kit=gpu-kit
flags=()
install=1
kit_egl=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --allow-llvmpipe|--quick) flags+=("$1") ;;
    --no-install) install=0 ;;
    --kit) kit="$2"; shift ;;
    --kit-egl) kit_egl=1 ;;
    *) echo "gpu-bench: unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
out="${OUT:-out/gpu-bench}"
mkdir -p "$out"
python="${PYTHON:-python3}"
tmp="${TMPDIR:-/tmp}"
if [[ $install -eq 1 ]]; then
  if [[ ! -f "$kit/kit.json" ]]; then
    echo "gpu-bench: no kit at $kit (run make gpu-kit where there is a network)" >&2
    exit 2
  fi
  # --target and --no-deps: the wheels land in a folder of their own and the machine's own
  # packages serve the rest, in a virtualenv as in a plain interpreter (a venv made from it with
  # --system-site-packages would see the base interpreter's packages, not the machine's);
  # --isolated: no pip configuration adds an index or a folder of wheels beside the kit
  site="$tmp/toonlit-gpu-site"
  rm -rf "$site"
  "$python" -m pip install -q --isolated --no-index --no-deps --no-compile \
    --target "$site" "$kit"/wheels/*.whl
  export PYTHONPATH="$site${PYTHONPATH:+:$PYTHONPATH}"
  echo "gpu-bench: the kit's $(ls "$kit"/wheels/*.whl | wc -l) wheels installed into $site"
  # what the kit left out, and which figures need it
  "$python" -c 'import json,sys; k=json.load(open(sys.argv[1])); [print(f"gpu-bench: the kit lacks {n}: {w}") for n, w in k["left_out"].items()]' "$kit/kit.json"
  # the EGL and GL loaders: the system's, else the kit's libglvnd unpacked beside the run
  if [[ $kit_egl -eq 1 ]] || ! "$python" -c 'import ctypes; ctypes.CDLL("libEGL.so.1"); ctypes.CDLL("libGL.so.1")' 2>/dev/null; then
    egl="$tmp/toonlit-gpu-egl"
    rm -rf "$egl"
    mkdir -p "$egl"
    for deb in "$kit"/debs/*.deb; do
      [[ -f "$deb" ]] || { echo "gpu-bench: the kit has no EGL loader packages" >&2; exit 2; }
      dpkg-deb -x "$deb" "$egl"
    done
    libs=$(dirname "$(find "$egl" -name 'libEGL.so.1' | head -n 1)")
    export LD_LIBRARY_PATH="$libs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
    echo "gpu-bench: EGL loader from the kit (libglvnd in $libs)"
  else
    echo "gpu-bench: EGL loader from the system"
  fi
fi
# libglvnd finds the NVIDIA driver through its vendor file; the GPU machine keeps it beside the
# driver (/usr/local/nvidia), where the loader does not look by itself
if [[ -z "${__EGL_VENDOR_LIBRARY_FILENAMES:-}" ]]; then
  for vendor in /usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json \
      /usr/share/glvnd/egl_vendor.d/10_nvidia.json /etc/glvnd/egl_vendor.d/10_nvidia.json; do
    if [[ -f "$vendor" ]]; then
      export __EGL_VENDOR_LIBRARY_FILENAMES="$vendor"
      echo "gpu-bench: EGL vendor file $vendor"
      break
    fi
  done
fi
# the goldens' shared models: beside the checkout, else the kit's copies
if [[ -z "${TOONLIT_SHARED:-}" && ! -d ../shared/assets && -d "$kit/assets" ]]; then
  export TOONLIT_SHARED="$PWD/$kit"
fi
timeout 480 "$python" scripts/gpu_bench.py --out "$out" ${flags[@]+"${flags[@]}"}
