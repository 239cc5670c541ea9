"""Every GPU figure in one run: what scripts/gpu-bench.sh runs once the kit is installed.

Steps, each timed and recorded (a step that fails is recorded with its error and the run goes
on, except the first):
1. the EGL context: the GL renderer is printed, and the run stops (exit 3) if it is llvmpipe
   (Mesa's software rasteriser) unless --allow-llvmpipe says that is what is wanted;
2. the golden scenes (tests/golden.py) rendered and compared with their PNGs: identical, or how
   far off (largest difference, share of pixels beyond the goldens' tolerance);
3. toonlit bench render, finish, encode, frames (the benchmarks' own reports);
4. bench http with 1, 2 and 4 GL workers, 1 and 8 clients;
5. a 4096 x 4096 render of the standard scene, end to end to PNG.
Writes OUT/gpu-bench.json (everything) and OUT/gpu-bench.md (one table).

Run: python scripts/gpu_bench.py --out DIR [--allow-llvmpipe] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
import traceback
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def step(report: dict[str, Any], name: str, fn: Any) -> Any:
    t0 = time.perf_counter()
    try:
        value = fn()
        report["steps"][name] = {
            "ok": True,
            "seconds": round(time.perf_counter() - t0, 2),
            "result": value,
        }
        print(f"gpu-bench: {name}: done in {time.perf_counter() - t0:.1f} s", flush=True)
        return value
    except Exception as e:  # noqa: BLE001 - recorded, and the other steps still run
        report["steps"][name] = {
            "ok": False,
            "seconds": round(time.perf_counter() - t0, 2),
            "error": f"{type(e).__name__}: {e}",
            "trace": traceback.format_exc(limit=4),
        }
        print(f"gpu-bench: {name}: FAILED: {type(e).__name__}: {e}", flush=True)
        return None


def egl_devices() -> dict[str, Any]:
    """The EGL devices the loader enumerates (EGL_EXT_device_enumeration), each with what it says
    of itself, and the settings that pick one: printed before any figure, so a run on the wrong
    device (or on llvmpipe beside the GPU) says so at once."""
    import ctypes

    from renderer.gl.context import DEVICE_INDEX_ENV

    info: dict[str, Any] = {
        "device_index": os.environ.get(DEVICE_INDEX_ENV, "0 (default)"),
        "vendor_files": os.environ.get("__EGL_VENDOR_LIBRARY_FILENAMES", "(the loader's own)"),
        "devices": [],
    }
    try:
        egl = ctypes.CDLL("libEGL.so.1")
    except OSError as e:
        info["error"] = f"libEGL.so.1: {e}"
        return info
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    query_devices = egl.eglGetProcAddress(b"eglQueryDevicesEXT")
    query_string = egl.eglGetProcAddress(b"eglQueryDeviceStringEXT")
    if not query_devices or not query_string:
        info["error"] = "no EGL_EXT_device_enumeration"
        return info
    devices_fn = ctypes.CFUNCTYPE(
        ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_int)
    )(query_devices)
    string_fn = ctypes.CFUNCTYPE(ctypes.c_char_p, ctypes.c_void_p, ctypes.c_int)(query_string)
    count = ctypes.c_int(0)
    devices_fn(0, None, ctypes.byref(count))
    devices = (ctypes.c_void_p * max(count.value, 1))()
    devices_fn(count.value, devices, ctypes.byref(count))
    # EGL_EXTENSIONS, EGL_VENDOR; EGL_RENDERER_EXT (EXT_device_query_name), EGL_DRM_DEVICE_FILE_EXT
    names = {"extensions": 0x3055, "vendor": 0x3053, "renderer": 0x335F, "drm_file": 0x3233}
    for k in range(count.value):
        entry = {}
        for key, enum in names.items():
            value = string_fn(devices[k], enum)
            if value:
                entry[key] = value.decode(errors="replace")
        info["devices"].append(entry)
    return info


def describe_egl(info: dict[str, Any]) -> list[str]:
    lines = [
        f"EGL device index {info['device_index']}; vendor files {info['vendor_files']}; "
        f"{len(info['devices'])} EGL devices" + (f" ({info['error']})" if "error" in info else "")
    ]
    for k, d in enumerate(info["devices"]):
        what = ", ".join(d[key] for key in ("vendor", "renderer", "drm_file") if key in d) or d.get(
            "extensions", "?"
        )
        lines.append(f"EGL device {k}: {what}")
    return lines


def goldens() -> dict[str, Any]:
    import numpy as np

    from renderer.gl import GLRenderer
    from renderer.images import decode_image
    from tests import golden

    gl = GLRenderer()
    out: dict[str, Any] = {}
    try:
        for name, doc in golden.golden_scenes().items():
            mesh_file = doc.get("mesh", {}).get("file")
            if mesh_file and not Path(mesh_file).is_absolute():
                mesh_file = str(golden.EXAMPLES / mesh_file)
            if mesh_file and not Path(mesh_file).exists():
                out[name] = {"skipped": f"model missing: {mesh_file}"}
                continue
            actual = golden.render(doc, gl)
            expected = decode_image((golden.GOLDEN_DIR / f"{name}.png").read_bytes(), (name,), 4096)
            if expected.shape != actual.shape:
                out[name] = {"identical": False, "why": f"shape {actual.shape} vs {expected.shape}"}
                continue
            delta = np.abs(actual.astype(int) - expected.astype(int)).max(axis=2)
            out[name] = {
                "identical": bool((delta == 0).all()),
                "max_difference": int(delta.max()),
                "pixels_differing": round(float((delta > 0).mean()), 6),
                "beyond_tolerance": round(float((delta > golden.MAX_DELTA).mean()), 6),
                "within_tolerance": bool((delta > golden.MAX_DELTA).mean() <= golden.MAX_SHARE),
            }
    finally:
        gl.release()
    return out


def bench(which: str, repeat: int) -> dict[str, Any]:
    from service import bench as benches

    report = benches.run(which, repeat)
    report["text"] = benches.format_report(report)
    return report


def http(quick: bool) -> dict[str, Any]:
    from service import bench as benches
    from service.bench.http import run as run_http

    report = run_http(
        repeat=2 if quick else 20,
        requests=16 if quick else 500,
        clients=8,
        workers=[1] if quick else [1, 2, 4],
        per_client=2 if quick else 40,
    )
    report["text"] = benches.format_report(report)
    return report


def big_render(repeat: int) -> dict[str, Any]:
    from renderer.gl import GLRenderer
    from schemas.parse import parse_scene
    from service.bench.scenes import standard_scene_doc
    from service.render import render_document

    doc = {**standard_scene_doc(), "image": {"width": 4096, "height": 4096}}
    doc["outputs"] = {"images": ["final"], "vertices": False}
    gl = GLRenderer()
    times = []
    try:
        for _ in range(repeat + 1):  # the first compiles and allocates
            t0 = time.perf_counter()
            result = render_document(parse_scene(doc), renderer=gl)
            times.append(time.perf_counter() - t0)
        png = len(result.images["final"])
    finally:
        gl.release()
    return {
        "median_ms": round(statistics.median(times[1:]) * 1e3, 2),
        "runs": repeat,
        "png_bytes": png,
    }


def markdown(report: dict[str, Any]) -> str:
    s = report["steps"]
    rows = [("GL renderer", report["gl_renderer"])]
    rows += [("EGL", line) for line in describe_egl(report["egl"])]

    def result(name: str) -> Any:
        return s.get(name, {}).get("result") if s.get(name, {}).get("ok") else None

    g = result("goldens")
    if g is not None:
        same = sum(1 for v in g.values() if v.get("identical"))
        off = {k: v for k, v in g.items() if "identical" in v and not v["identical"]}
        rows.append(("goldens identical", f"{same} of {len(g)}"))
        for k, v in off.items():
            rows.append(
                (
                    f"golden {k}",
                    f"max diff {v.get('max_difference')}, {v.get('pixels_differing', 0):.2%} of pixels, within tolerance: {v.get('within_tolerance')}",
                )
            )
        for k, v in g.items():
            if "skipped" in v:
                rows.append((f"golden {k}", v["skipped"]))
    r = result("bench render")
    if r is not None:
        rows.append(("render: standard scene 512x512 to PNG (median ms)", f"{r['median_ms']:.2f}"))
        rows.append(("render: against the fair floor", f"{r['ratio']:.3f}x"))
    for name in ("bench finish", "bench encode", "bench frames", "bench http"):
        r = result(name)
        if r is not None:
            rows.append(
                (name, r["text"].splitlines()[1].strip() if len(r["text"].splitlines()) > 1 else "")
            )
    h = result("bench http")
    if h is not None:
        for workers, rates in h.get("throughput_by_gl_workers", {}).items():
            rows.append(
                (f"http {workers}", ", ".join(f"{k}: {v:.1f} req/s" for k, v in rates.items()))
            )
    b = result("render 4096x4096")
    if b is not None:
        rows.append(("render 4096x4096 to PNG (median ms)", f"{b['median_ms']:.1f}"))
    for name, st in s.items():
        if not st["ok"]:
            rows.append((f"{name}: FAILED", st["error"]))
    lines = [f"Machine: {report['machine']}; Python {report['python']}; {report['when']}", "",
             "| step | figure |", "|---|---|"]  # fmt: skip
    lines += [f"| {a} | {str(b).replace('|', '/')} |" for a, b in rows]
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description="every GPU figure in one run")
    ap.add_argument("--out", required=True)
    ap.add_argument("--allow-llvmpipe", action="store_true", help="run on Mesa's llvmpipe (tests)")
    ap.add_argument("--quick", action="store_true", help="one repetition of everything (tests)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    kit = ROOT / "gpu-kit" / "assets"
    if (
        kit.is_dir()
        and "TOONLIT_SHARED" not in os.environ
        and not (ROOT.parent / "shared").is_dir()
    ):
        os.environ["TOONLIT_SHARED"] = str(kit.parent)  # the kit carries the goldens' models
    from renderer.gl.context import create_context, renderer_name

    egl = egl_devices()
    for line in describe_egl(egl):
        print(f"gpu-bench: {line}", flush=True)
    ctx = create_context()
    name = renderer_name(ctx)
    ctx.release()
    print(f"gpu-bench: GL renderer {name}", flush=True)
    if "llvmpipe" in name.lower() and not args.allow_llvmpipe:
        print("gpu-bench: this is Mesa's software rasteriser, not the GPU: stopping (the NVIDIA "
              "EGL vendor library was not picked; --allow-llvmpipe runs anyway)", file=sys.stderr)  # fmt: skip
        return 3
    report: dict[str, Any] = {
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
        "python": platform.python_version(),
        "gl_renderer": name,
        "egl": egl,
        "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "quick": args.quick,
        "steps": {},
    }
    q = args.quick
    step(report, "goldens", goldens)
    for which, repeat in (("render", 2 if q else 40), ("finish", 1 if q else 5), ("encode", 1 if q else 20), ("frames", 1 if q else 3)):  # fmt: skip
        step(report, f"bench {which}", lambda w=which, n=repeat: bench(w, n))
    step(report, "bench http", lambda: http(q))
    step(report, "render 4096x4096", lambda: big_render(1 if q else 5))
    (out / "gpu-bench.json").write_text(json.dumps(report, indent=1, default=str))
    (out / "gpu-bench.md").write_text(markdown(report))
    print((out / "gpu-bench.md").read_text())
    return 0 if all(st["ok"] for st in report["steps"].values()) else 1


if __name__ == "__main__":
    sys.exit(main())
