"""toonlit bench render: the standard scene to PNG against the fair floor, the pixel rate's tiers,
vertex-heavy meshes and a 4096 x 4096 frame."""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from service.bench import hooks
from service.bench.scenes import standard_scene_doc
from service.bench.timing import gl_info, machine, where


def run(repeat: int) -> dict[str, Any]:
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
        pixels = hooks.draw_floor(renderer, scene, timings)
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
            hooks.draw_floor(renderer, s)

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


def format_report(r: dict[str, Any]) -> str:
    return (
        f"toonlit bench render ({where(r)})\n"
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
