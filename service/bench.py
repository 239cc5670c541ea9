"""Benchmarks (`toonlit bench ...`): they print numbers; nothing here asserts a goal."""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from typing import Any

import numpy as np

from renderer import gx, shadergen
from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from service import bench_hooks


def machine() -> dict[str, Any]:

    return {
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
    }


def one_against_many(
    post: Any, one: dict[str, Any], many: list[dict[str, Any]], repeat: int
) -> tuple[float, float]:
    """Median seconds of posting `one` scene against posting each of `many`, in interleaved
    rounds after one warm round of each (programs compiled, caches filled)."""

    def run(docs: list[dict[str, Any]]) -> None:
        for d in docs:
            r = post("/v1/render", json=d)
            assert r.status_code == 200, r.text

    run([one])
    run(many)
    t_one: list[float] = []
    t_many: list[float] = []
    for _ in range(repeat):
        for docs, acc in (([one], t_one), (many, t_many)):  # interleaved: drift hits both
            t0 = time.perf_counter()
            run(docs)
            acc.append(time.perf_counter() - t0)
    return statistics.median(t_one), statistics.median(t_many)


def _median_time(fn: Any, repeat: int) -> tuple[float, list[float]]:
    fn()  # warm
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def reference(repeat: int) -> dict[str, Any]:
    """8 lights in all 4 channels over an icosphere of detail 7 (163,842 vertices)."""
    kinds = ["point", "spot", "directional", "specular"] * 2
    lights = []
    for i, kind in enumerate(kinds):
        light: dict[str, Any] = {"kind": kind, "color": [200, 180 - 10 * i, 60 + 20 * i, 255]}
        if kind in ("point", "spot"):
            light["position"] = [2.0 - i * 0.5, 1.5, 2.0]
        if kind != "point":
            light["direction"] = [-0.3 + 0.1 * i, -1.0, -0.5]
        if kind == "spot":
            light["spot"] = {"cutoff": 40.0, "fn": "cos2"}
            light["distance"] = {"ref_distance": 2.0, "ref_brightness": 0.5, "fn": "medium"}
        lights.append(light)
    channel = {"lighting": True, "diffuse": "clamp", "attenuation": "spot"}
    document = parse_scene(
        {
            "mesh": {"builtin": "sphere", "detail": 7},
            "lights": lights,
            "channels": {
                "color0": channel,
                "alpha0": {**channel, "diffuse": "signed"},
                "color1": {**channel, "attenuation": "none"},
                "alpha1": {**channel, "diffuse": "none", "attenuation": "specular"},
            },
            "accuracy": "reference",
        }
    )
    scene = to_render_scene(document)
    n = scene.mesh.vertex_count
    evaluations = n * sum(len(c.lights) for c in scene.channels if c.lighting)
    med, times = _median_time(lambda: gx.evaluate(scene), repeat)
    return {
        "benchmark": "reference",
        "vertices": n,
        "lights": len(scene.lights),
        "lit_channels": sum(c.lighting for c in scene.channels),
        "vertex_light_evaluations": evaluations,
        "median_s": med,
        "times_s": times,
        "evaluations_per_s": evaluations / med,
        "goal_evaluations_per_s": 10e6,
        **machine(),
    }


def gl_info(renderer: Any) -> dict[str, Any]:
    from renderer.gl.context import jit_mode

    return {"gl_renderer": renderer.renderer, "jit": jit_mode(renderer.renderer)}


def _where(r: dict[str, Any]) -> str:
    """The GL renderer, its JIT mode (llvmpipe) and the machine, for every report's first line."""
    return f"{r['gl_renderer']}, JIT {r.get('jit', '?')}; {r['processor']}, {r['cpus']} CPUs"


def standard_scene_doc() -> dict[str, Any]:
    """The standard scene: icosphere detail 5, 512x512, a spot and a specular light, two lit
    channels, colour texgen into a 2D ramp, hardware accuracy."""
    ramp = [
        [[20 + 60 * i, 30 + 40 * i, 90 + 40 * i, 255] for i in range(4)],
        [[60 + 60 * i, 20 + 30 * i, 20 + 20 * i, 255] for i in range(4)],
    ]
    return {
        "mesh": {"builtin": "sphere", "detail": 5},
        "image": {"width": 512, "height": 512},
        "lights": [
            {
                "kind": "spot",
                "position": [1.5, 2.0, 2.5],
                "direction": [-1.5, -2.0, -2.5],
                "color": [255, 0, 255, 255],
                "spot": {"cutoff": 40.0, "fn": "cos2"},
                "distance": {"ref_distance": 3.0, "ref_brightness": 0.6, "fn": "gentle"},
            },
            {"kind": "specular", "direction": [-1.0, -1.0, -1.0], "shininess": 20.0},
        ],
        "channels": {
            "color1": {"lighting": True, "lights": [0], "diffuse": "clamp", "attenuation": "spot"},
            "alpha0": {
                "lighting": True,
                "lights": [1],
                "diffuse": "none",
                "attenuation": "specular",
            },
            "color0": {"lighting": False},
        },
        "registers": {
            "material1": [255, 192, 255, 255],
            "ambient1": [30, 255, 0, 255],
            "ambient0": [0, 0, 0, 0],
        },
        "texgens": [{"source": "color1"}],
        "textures": [{"rows": ramp}],
        "stages": [
            {"texgen": 0, "texture": 0, "preset": "replace"},
            {
                "raster": "pair0",
                "color": {"a": "prev", "b": "one", "c": "raster_alpha", "d": "zero"},
                "alpha": {"a": "zero", "b": "zero", "c": "zero", "d": "one"},
            },
        ],
        "accuracy": "hardware",
        "outputs": {"images": ["final"], "vertices": False},
    }


def render(repeat: int) -> dict[str, Any]:
    """The standard scene warm, in-process, to PNG bytes, against the fair floor: the same mesh
    drawn with a trivial shader and read back, and the standard scene's own final image encoded
    by the same encoder, in the same run."""
    from renderer.gl import GLRenderer
    from renderer.images import encode_png, png_mode

    renderer = GLRenderer()
    scene = to_render_scene(parse_scene(standard_scene_doc()))

    stages: dict[str, list[float]] = {}

    def note(prefix: str, timings: dict[str, float], t_encode: float) -> None:
        for k, v in {**timings, "encode": t_encode}.items():
            stages.setdefault(f"{prefix}{k}", []).append(v)

    def full() -> bytes:
        frame = renderer.render(scene)
        t0 = time.perf_counter()
        png = encode_png(frame.images["final"])
        note("", frame.timings_ms, (time.perf_counter() - t0) * 1e3)
        return png

    # the fair floor encodes the standard scene's own final image (with the same encoder and
    # settings): PNG cost depends on the image, and the floor's silhouette has 2 colours where
    # the banded image has hundreds
    own_image = np.ascontiguousarray(renderer.render(scene).images["final"])

    def floor() -> bytes:
        timings: dict[str, float] = {}
        pixels = bench_hooks.draw_floor(renderer, scene, timings)
        assert pixels.shape == own_image.shape
        t0 = time.perf_counter()
        png = encode_png(own_image[::-1])  # bottom-up, as the readback hands it over
        note("floor_", timings, (time.perf_counter() - t0) * 1e3)
        return png

    # interleave so that drift on a shared machine hits both alike
    full(), floor()
    t_full: list[float] = []
    t_floor: list[float] = []
    for _ in range(repeat):
        for fn, acc in ((full, t_full), (floor, t_floor)):
            t0 = time.perf_counter()
            fn()
            acc.append(time.perf_counter() - t0)
    med_full, med_floor = statistics.median(t_full), statistics.median(t_floor)
    pairs = sorted(a / b for a, b in zip(t_full, t_floor, strict=True))
    medians = {k: statistics.median(v) for k, v in sorted(stages.items())}
    # where the time over the floor goes, stage by stage; "the rest" is Python and GL set-up
    over = {k: medians[k] - medians[f"floor_{k}"] for k in ("raster", "readback", "encode")}
    over["the rest"] = (med_full - med_floor) * 1e3 - sum(over.values())
    report = {
        "benchmark": "render",
        "vertices": scene.mesh.vertex_count,
        "image": "512x512",
        "median_ms": med_full * 1e3,
        "floor_median_ms": med_floor * 1e3,
        "ratio": med_full / med_floor,
        # the spread of the interleaved pairs' own ratios: what one more run may show
        "pair_ratio_quartiles": [pairs[len(pairs) // 4], pairs[(3 * len(pairs)) // 4]],
        "stages_median_ms": medians,
        "over_floor_ms": over,
        "goal_ratio": 1.15,
        "png_mode": png_mode(),
        "runs": repeat,
        "pixel_rate": _pixel_rate_tiers(renderer, max(5, repeat // 4)),
        "vertex_heavy": _vertex_heavy(renderer, max(3, repeat // 8)),
        "large_frame": _large_frame(max(3, repeat // 8)),
        "goal_large_frame_ms": 30.0,
        "goal_vertex_heavy_ratio": 1.4,
        "goal_reference_pixel_ratio": 2.5,
        **gl_info(renderer),
        **machine(),
    }
    renderer.release()
    return report


def _large_frame(repeat: int) -> dict[str, Any]:
    """The standard scene at 4096x4096 (final image only), rendered again and again: the
    targets' making (or finding) and the readback, medians of the renders after the first, with
    the default frame budget and with one that holds the frame (TOONLIT_FRAME_CACHE_BYTES)."""
    import gc

    from renderer.gl import GLRenderer

    doc = {**standard_scene_doc(), "image": {"width": 4096, "height": 4096}}
    doc["outputs"] = {"images": ["final"], "vertices": False}
    scene = to_render_scene(parse_scene(doc))
    rows = {}
    for name, budget in (("default budget", None), ("256 MiB budget", 256 << 20)):
        renderer = GLRenderer(frame_budget=budget)
        spent = []
        for k in range(repeat + 1):
            frame = renderer.render(scene)
            t = frame.timings_ms
            if k:
                spent.append(t["targets"] + t["readback"])
            del frame
            gc.collect()  # the frame's images released, as after an answer
        renderer.release()
        rows[name] = statistics.median(spent)
    return rows


def _vertex_heavy(renderer: Any, repeat: int) -> dict[str, Any]:
    """The standard scene's lighting on a 1M-vertex mesh (the knot of detail 7) and a 655k one
    (the sphere of detail 8), each against its trivial draw (the floor's shader), interleaved,
    the final image read back (no encode): medians in ms."""
    from renderer.mesh import MeshLimits

    rows = []
    for mesh in ({"builtin": "knot", "detail": 7}, {"builtin": "sphere", "detail": 8}):
        doc = {**standard_scene_doc(), "mesh": mesh}
        doc["outputs"] = {"images": ["final"], "vertices": False}
        scene = to_render_scene(parse_scene(doc), limits=MeshLimits(max_vertices=2_000_000))

        def draw_toon(s: Any = scene) -> None:
            renderer.render(s)

        def draw_trivial(s: Any = scene) -> None:
            bench_hooks.draw_floor(renderer, s)

        fns = {"toon": draw_toon, "trivial": draw_trivial}
        times: dict[str, list[float]] = {k: [] for k in fns}
        for fn in fns.values():
            fn()
        for _ in range(repeat):
            for k, fn in fns.items():
                t0 = time.perf_counter()
                fn()
                times[k].append((time.perf_counter() - t0) * 1e3)
        toon, trivial = statistics.median(times["toon"]), statistics.median(times["trivial"])
        rows.append(
            {
                "mesh": f"{mesh['builtin']} {mesh['detail']}",
                "vertices": scene.mesh.vertex_count,
                "toon_ms": toon,
                "trivial_ms": trivial,
                "ratio": toon / trivial,
            }
        )
    return {"rows": rows}


def _pixel_rate_tiers(renderer: Any, repeat: int) -> dict[str, float]:
    """The standard scene at the pixel rate, hardware and reference tiers interleaved, to PNG:
    medians in ms and their ratio."""
    from renderer.images import encode_png

    doc = {**standard_scene_doc(), "lighting_rate": "pixel"}
    scenes = {
        tier: to_render_scene(parse_scene({**doc, "accuracy": tier}))
        for tier in ("hardware", "reference")
    }
    times: dict[str, list[float]] = {tier: [] for tier in scenes}
    for scene in scenes.values():
        encode_png(renderer.render(scene).images["final"])  # warm
    for _ in range(repeat):
        for tier, scene in scenes.items():
            t0 = time.perf_counter()
            encode_png(renderer.render(scene).images["final"])
            times[tier].append((time.perf_counter() - t0) * 1e3)
    hw, ref = statistics.median(times["hardware"]), statistics.median(times["reference"])
    return {"hardware_ms": hw, "reference_ms": ref, "ratio": ref / hw}


def _specialise_docs() -> dict[str, dict[str, Any]]:
    mesh = {"builtin": "knot", "detail": 7}  # 1,048,576 vertices
    one = {
        "mesh": mesh,
        "lights": [{"kind": "point", "position": [1.0, 2.0, 3.0]}],
        "outputs": {"images": [], "vertices": True},
    }
    lights = [
        {
            "kind": "spot",
            "position": [float(i) - 4.0, 2.0, 3.0],
            "direction": [0.0, -1.0, -1.0],
            "spot": {"cutoff": 45.0, "fn": "cos"},
            "distance": {"fn": "medium"},
        }
        for i in range(8)
    ]
    lit = {"lighting": True, "diffuse": "clamp", "attenuation": "spot"}
    eight = {
        "mesh": mesh,
        "lights": lights,
        "outputs": {"images": [], "vertices": True},
        "channels": {
            "color0": lit,
            "alpha0": {**lit, "diffuse": "signed"},
            "color1": {**lit, "attenuation": "none"},
            "alpha1": {**lit, "attenuation": "specular", "diffuse": "none"},
        },
    }
    return {"1 light, 1 channel": one, "8 lights, 4 channels": eight}


def specialise(repeat: int) -> dict[str, Any]:
    """Vertex-stage cost on a 1M-vertex mesh under the specialised program and the ubershader."""
    from renderer.gl import GLRenderer

    renderer = GLRenderer()
    rows = []
    for name, doc in _specialise_docs().items():
        scene = to_render_scene(parse_scene(doc))
        spec = statistics.median(
            bench_hooks.time_vertex_stage(renderer, scene, ubershader=False, repeat=repeat)
        )
        uber = statistics.median(
            bench_hooks.time_vertex_stage(renderer, scene, ubershader=True, repeat=repeat)
        )
        rows.append(
            {
                "scene": name,
                "vertices": scene.mesh.vertex_count,
                "specialised_ms": spec * 1e3,
                "ubershader_ms": uber * 1e3,
                "ratio": spec / uber,
            }
        )
    report = {
        "benchmark": "specialise",
        "rows": rows,
        "goal_ratio_1_light": 0.5,
        "runs": repeat,
        **gl_info(renderer),
        **machine(),
    }
    renderer.release()
    return report


def compile_(repeat: int) -> dict[str, Any]:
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


def _rss_kib(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def preview_scene_doc() -> dict[str, Any]:
    """The preview page's first request: the demo scene with every image and the dump."""
    from service.http.ops import DEMO_SCENE

    doc: dict[str, Any] = json.loads(DEMO_SCENE.read_text())
    doc["outputs"] = {"images": list(shadergen.IMAGES), "vertices": True}
    return doc


BENCHMARKS = {
    "reference": reference,
    "render": render,
    "specialise": specialise,
    "compile": compile_,
}
# the benchmarks in modules of their own (service/bench_NAME.py): each has a function of the
# benchmark's name and a format_report
ELSEWHERE = ("http", "finish", "encode", "batch", "frames", "stability", "placement")


def _module(which: str) -> Any:
    import importlib

    return importlib.import_module(f"service.bench_{which}")


def run(which: str, repeat: int) -> dict[str, Any]:
    if which in ELSEWHERE:
        report: dict[str, Any] = getattr(_module(which), which)(repeat)
        return report
    return BENCHMARKS[which](repeat)


def format_report(r: dict[str, Any]) -> str:
    if r["benchmark"] in ELSEWHERE:
        text: str = _module(r["benchmark"]).format_report(r)
        return text
    if r["benchmark"] == "reference":
        return (
            f"toonlit bench reference ({r['processor']}, {r['cpus']} CPUs, Python {r['python']})\n"
            f"  {r['vertices']} vertices x {r['lights']} lights x {r['lit_channels']} channels = "
            f"{r['vertex_light_evaluations']} vertex-light evaluations\n"
            f"  median {r['median_s'] * 1e3:.1f} ms over {len(r['times_s'])} runs -> "
            f"{r['evaluations_per_s'] / 1e6:.1f} M evaluations/s (goal >= "
            f"{r['goal_evaluations_per_s'] / 1e6:.0f} M/s)"
        )
    if r["benchmark"] == "render":
        return (
            f"toonlit bench render ({_where(r)})\n"
            f"  standard scene ({r['vertices']} vertices, {r['image']}, hardware accuracy) to PNG: "
            f"median {r['median_ms']:.2f} ms over {r['runs']} runs\n"
            f"  fair floor (same mesh, trivial shader, readback; the scene's own image to PNG, "
            f"{r.get('png_mode', '?')} mode): median {r['floor_median_ms']:.2f} ms\n"
            f"  ratio {r['ratio']:.3f}x the floor (goal <= {r['goal_ratio']}x); interleaved pairs' "
            f"ratios, quartiles {r['pair_ratio_quartiles'][0]:.3f}-{r['pair_ratio_quartiles'][1]:.3f}\n"
            "  stage medians (ms): "
            + ", ".join(f"{k} {v:.2f}" for k, v in r["stages_median_ms"].items())
            + "\n  over the floor (ms): "
            + ", ".join(f"{k} {v:+.2f}" for k, v in r["over_floor_ms"].items())
            + f"; the goal allows {(r['goal_ratio'] - 1) * r['floor_median_ms']:+.2f} in all\n"
            f"  pixel rate, to PNG: hardware {r['pixel_rate']['hardware_ms']:.1f} ms, reference "
            f"{r['pixel_rate']['reference_ms']:.1f} ms: {r['pixel_rate']['ratio']:.2f}x (goal <= "
            f"{r['goal_reference_pixel_ratio']}x)"
            + "".join(
                f"\n  vertex-heavy, {v['mesh']} ({v['vertices']} vertices): toon {v['toon_ms']:.1f} ms, "
                f"trivial {v['trivial_ms']:.1f} ms: {v['ratio']:.2f}x (goal <= "
                f"{r['goal_vertex_heavy_ratio']}x)"
                for v in r["vertex_heavy"]["rows"]
            )
            + "\n  4096x4096, a render after the first, targets + readback: "
            + ", ".join(f"{k} {v:.1f} ms" for k, v in r["large_frame"].items())
            + f" (goal <= {r['goal_large_frame_ms']:.0f} ms)"
        )
    if r["benchmark"] == "specialise":
        lines = [f"toonlit bench specialise ({_where(r)})"]
        lines.append(f"  vertex stage (transform feedback), median over {r['runs']} passes:")
        for row in r["rows"]:
            lines.append(
                f"  {row['scene']:<22} {row['vertices']} vertices: specialised {row['specialised_ms']:.1f} ms, "
                f"ubershader {row['ubershader_ms']:.1f} ms, ratio {row['ratio']:.3f}"
            )
        lines.append(f"  goal: 1-light specialised <= {r['goal_ratio_1_light']}x the ubershader")
        return "\n".join(lines)
    if r["benchmark"] == "compile":
        return (
            f"toonlit bench compile ({_where(r)})\n"
            f"  generate + compile (+ driver JIT at first draw) on a cache miss, cold (Mesa's shader "
            f"cache off): median {r['median_ms']:.1f} ms, max {r['max_ms']:.1f} ms over {r['misses']} "
            f"misses (goal <= {r['goal_ms']:.0f} ms)\n"
            f"  the same cold misses under llvmpipe's optimising JIT (TOONLIT_JIT_OPTIMISE=1): "
            f"median {r['optimising_jit_median_ms']:.1f} ms, max {r['optimising_jit_max_ms']:.1f} ms\n"
            f"  the same misses with Mesa's on-disk shader cache as it is: median "
            f"{r['driver_cache_median_ms']:.1f} ms, max {r['driver_cache_max_ms']:.1f} ms"
        )
    return str(r)
