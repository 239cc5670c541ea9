"""toonlit bench reference: the CPU reference's vertex-light evaluations a second."""

from __future__ import annotations

from typing import Any

from renderer import gx
from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from schemas.scene import Scene
from service.bench.timing import machine, median_time


def document() -> Scene:
    """The scene: 8 lights in all 4 channels over an icosphere of detail 7 (163,842 vertices)."""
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
    return parse_scene(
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


def run(repeat: int) -> dict[str, Any]:
    """8 lights in all 4 channels over an icosphere of detail 7 (163,842 vertices)."""
    scene = to_render_scene(document())
    n = scene.mesh.vertex_count
    evaluations = n * sum(len(c.lights) for c in scene.channels if c.lighting)
    med, times = median_time(lambda: gx.evaluate(scene), repeat)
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


def format_report(r: dict[str, Any]) -> str:
    return (
        f"toonlit bench reference ({r['processor']}, {r['cpus']} CPUs, Python {r['python']})\n"
        f"  {r['vertices']} vertices x {r['lights']} lights x {r['lit_channels']} channels = "
        f"{r['vertex_light_evaluations']} vertex-light evaluations\n"
        f"  median {r['median_s'] * 1e3:.1f} ms over {len(r['times_s'])} runs -> "
        f"{r['evaluations_per_s'] / 1e6:.1f} M evaluations/s (goal >= "
        f"{r['goal_evaluations_per_s'] / 1e6:.0f} M/s)"
    )
