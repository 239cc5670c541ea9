"""`toonlit bench finish`: what finished images cost, against the same render without them, in
one interleaved run: anti-aliasing (image.samples), outlines (each method, with and without
creases) and several frames in one request against one request a frame."""

from __future__ import annotations

import statistics
import time
from typing import Any

from schemas.boundary import to_render_scene
from schemas.parse import parse_scene

OUTLINE = {"color": [20, 10, 30, 255], "width": 2.0}
# goals of issue 15: the cost as a multiple of the plain render (frames: of 8 requests)
GOALS = {"samples 4": 1.3, "outline hull": 1.25, "outline screen": 1.25, "turntable 8": 0.75}


def _variants(base: dict[str, Any]) -> dict[str, dict[str, Any]]:
    image = base["image"]
    return {
        "plain": base,
        "samples 2": {**base, "image": {**image, "samples": 2}},
        "samples 4": {**base, "image": {**image, "samples": 4}},
        "outline hull": {**base, "outline": OUTLINE},
        "outline hull, creases": {**base, "outline": {**OUTLINE, "crease_angle": 45.0}},
        "outline screen": {**base, "outline": {**OUTLINE, "method": "screen"}},
        "outline screen, creases": {
            **base,
            "outline": {**OUTLINE, "method": "screen", "crease_angle": 45.0},
        },
        "outline lines": {**base, "outline": {**OUTLINE, "method": "lines"}},
        "outline lines, outer only": {
            **base,
            "outline": {**OUTLINE, "method": "lines", "inner": False},
        },
        "samples 4 + outline lines": {
            **base,
            "image": {**image, "samples": 4},
            "outline": {**OUTLINE, "method": "lines"},
        },
        "samples 4 + outline hull": {
            **base,
            "image": {**image, "samples": 4},
            "outline": OUTLINE,
        },
        # the look's extras, each against the look alone (its own row): simulated only when
        # asked, so each costs its stage and texture
        **_looks(base),
    }


def _looks(base: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The standard scene's mesh in the cel look (flat red, so that a highlight shows), alone
    and with its highlight, rim, both, and cast shadows."""
    keep = {k: v for k, v in base.items() if k in ("mesh", "image", "camera")}
    look = {"kind": "cel", "color": [200, 80, 80, 255]}
    return {
        "cel look": {**keep, "look": look},
        "cel look + highlight": {**keep, "look": {**look, "highlight": {"size": 0.2}}},
        "cel look + rim": {**keep, "look": {**look, "rim": {"width": 0.3}}},
        "cel look + highlight + rim": {
            **keep,
            "look": {**look, "highlight": {"size": 0.2}, "rim": {"width": 0.3}},
        },
        # a depth map from the look's light a frame (2048 texels, PCF 3x3), then its taps
        "cel look + shadows": {**keep, "look": {**look, "shadows": True}},
        "cel look + shadows, 1024, pcf 1": {
            **keep,
            "look": {**look, "shadows": {"size": 1024, "pcf": 1}},
        },
    }


def _frames(repeat: int, base: dict[str, Any], frames: int = 8) -> dict[str, Any]:
    """One request of an 8-frame turntable (the sprite sheet) against 8 requests of one frame
    each, from the same sides, through the service's HTTP app in-process (routing, validation,
    the GL worker, encoding: all but the socket)."""
    from fastapi.testclient import TestClient

    from service.http.app import create_app
    from service.settings import Settings

    doc = {k: v for k, v in base.items() if k != "camera"}
    turntable = {**doc, "turntable": {"frames": frames, "elevation": 20.0}}
    singles = [
        {**doc, "camera": {"azimuth": 360.0 * k / frames, "elevation": 20.0}} for k in range(frames)
    ]
    from service.bench.timing import one_against_many

    # no answer cache: with it, every timed round was a cache hit on both sides
    settings = Settings(answer_cache_bytes=0)
    with TestClient(create_app(settings), base_url="http://localhost") as client:
        m_one, m_many = one_against_many(client.post, turntable, singles, repeat)
    return {
        "frames": frames,
        "one_request_median_ms": m_one * 1e3,
        "separate_requests_median_ms": m_many * 1e3,
        "ratio": m_one / m_many,
    }


def run(repeat: int) -> dict[str, Any]:
    from renderer.gl import GLRenderer
    from renderer.images import encode_png
    from service.bench.scenes import standard_scene_doc
    from service.bench.timing import gl_info, machine

    renderer = GLRenderer()
    base = standard_scene_doc()
    scenes = {name: to_render_scene(parse_scene(d)) for name, d in _variants(base).items()}

    def run(name: str) -> None:
        encode_png(renderer.render(scenes[name]).images["final"])

    for name in scenes:
        run(name)  # warm: every program compiled
    times: dict[str, list[float]] = {name: [] for name in scenes}
    for _ in range(repeat):
        for name in scenes:  # interleaved: drift on a shared machine hits all alike
            t0 = time.perf_counter()
            run(name)
            times[name].append(time.perf_counter() - t0)
    medians = {name: statistics.median(t) * 1e3 for name, t in times.items()}
    plain = medians["plain"]
    rows = [
        {"case": name, "median_ms": ms, "ratio": ms / plain, "goal_ratio": GOALS.get(name)}
        for name, ms in medians.items()
    ]
    report = {
        "benchmark": "finish",
        "image": "512x512",
        "vertices": scenes["plain"].mesh.vertex_count,
        "max_samples": renderer.ctx.max_samples,
        "rows": rows,
        "turntable": _frames(max(3, repeat // 4), base),
        "goal_turntable_ratio": GOALS["turntable 8"],
        "runs": repeat,
        **gl_info(renderer),
        **machine(),
    }
    renderer.release()
    return report


def format_report(r: dict[str, Any]) -> str:
    from service.bench.timing import where

    lines = [
        f"toonlit bench finish ({where(r)})",
        f"  standard scene ({r['vertices']} vertices, {r['image']}) to PNG, median of {r['runs']} "
        f"interleaved runs; the context offers up to {r['max_samples']} samples",
    ]
    for row in r["rows"]:
        goal = f" (goal <= {row['goal_ratio']}x)" if row["goal_ratio"] else ""
        lines.append(
            f"  {row['case']:<32} {row['median_ms']:8.2f} ms  {row['ratio']:.3f}x plain{goal}"
        )
    t = r["turntable"]
    lines.append(
        f"  turntable of {t['frames']} frames in one request (the sheet): "
        f"{t['one_request_median_ms']:.1f} ms; {t['frames']} requests of one frame: "
        f"{t['separate_requests_median_ms']:.1f} ms -> {t['ratio']:.3f}x "
        f"(goal <= {r['goal_turntable_ratio']}x)"
    )
    return "\n".join(lines)
