"""toonlit bench compile: shader generation and compile on a cache miss, cold and warm."""

from __future__ import annotations

import json
import os
import statistics
import time
from typing import Any

from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from service.bench.scenes import standard_scene_doc
from service.bench.timing import gl_info, machine, where


def run(repeat: int) -> dict[str, Any]:
    """Shader generation plus compile on a cache miss, over distinct keys: cold (Mesa's own
    on-disk shader cache disabled, as on a fresh machine, measured in a child process since the
    driver reads the switch when it loads), the same cold misses under llvmpipe's optimising JIT
    (TOONLIT_JIT_OPTIMISE=1, the trade-off beside the default), and with the driver's cache as
    it is."""
    import subprocess
    import sys

    if os.environ.get("TOONLIT_BENCH_CHILD"):
        return _compile_misses(repeat)

    from renderer.gl.context import jit_environ

    def child(base: dict[str, str]) -> dict[str, Any]:
        env = {**base, "MESA_SHADER_CACHE_DISABLE": "true", "TOONLIT_BENCH_CHILD": "1"}
        argv = [sys.executable, "-m", "service.cli", "bench", "compile", "--json"]
        out = subprocess.run(
            [*argv, "--repeat", str(repeat)],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        result: dict[str, Any] = json.loads(out.stdout)
        return result

    cold = child(dict(os.environ))  # this process's mode, as configured
    optimised = child(jit_environ(optimise=True))
    warm = _compile_misses(repeat)
    return {
        **cold,
        "optimising_jit_median_ms": optimised["median_ms"],
        "optimising_jit_max_ms": optimised["max_ms"],
        "driver_cache_median_ms": warm["median_ms"],
        "driver_cache_max_ms": warm["max_ms"],
    }


def _compile_misses(repeat: int) -> dict[str, Any]:
    from renderer.gl import GLRenderer

    renderer = GLRenderer()
    base = standard_scene_doc()
    base["mesh"] = {"builtin": "sphere", "detail": 0}
    base["image"] = {"width": 8, "height": 8}
    times = []
    n = max(repeat, 5) * 4
    for k in range(n):
        doc = json.loads(json.dumps(base))
        doc["channels"]["color1"]["diffuse"] = ("clamp", "signed", "none")[k % 3]
        doc["channels"]["alpha1"] = {
            "lighting": True,
            "lights": [k % 2],
            "diffuse": "signed",
            "attenuation": ("spot", "none", "specular")[(k // 3) % 3],
        }
        doc["stages"][1]["color"]["scale"] = (1.0, 2.0, 4.0, 0.5)[(k // 9) % 4]
        doc["accuracy"] = ("hardware", "fast")[(k // 36) % 2]
        scene = to_render_scene(parse_scene(doc))
        misses = renderer.cache.stats.misses
        t0 = time.perf_counter()
        renderer.render(scene)
        first = time.perf_counter() - t0
        if renderer.cache.stats.misses == misses:
            continue  # a key seen before: no miss to measure
        t0 = time.perf_counter()
        renderer.render(scene)
        warm = time.perf_counter() - t0
        # Mesa compiles shader variants at the first draw, so the miss cost is the first
        # render less a warm one: generation, compile, link and the driver's JIT
        times.append((first - warm) * 1e3)
    report = {
        "benchmark": "compile",
        "misses": len(times),
        "median_ms": statistics.median(times),
        "max_ms": max(times),
        "goal_ms": 50.0,
        **gl_info(renderer),
        **machine(),
    }
    renderer.release()
    return report


def format_report(r: dict[str, Any]) -> str:
    return (
        f"toonlit bench compile ({where(r)})\n"
        f"  generate + compile (+ driver JIT at first draw) on a cache miss, cold (Mesa's shader "
        f"cache off): median {r['median_ms']:.1f} ms, max {r['max_ms']:.1f} ms over {r['misses']} "
        f"misses (goal <= {r['goal_ms']:.0f} ms)\n"
        f"  the same cold misses under llvmpipe's optimising JIT (TOONLIT_JIT_OPTIMISE=1): "
        f"median {r['optimising_jit_median_ms']:.1f} ms, max {r['optimising_jit_max_ms']:.1f} ms\n"
        f"  the same misses with Mesa's on-disk shader cache as it is: median "
        f"{r['driver_cache_median_ms']:.1f} ms, max {r['driver_cache_max_ms']:.1f} ms"
    )
