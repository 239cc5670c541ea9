"""toonlit bench specialise: the vertex stage under the specialised program and the ubershader."""

from __future__ import annotations

import statistics
from typing import Any

from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from service.bench import hooks
from service.bench.timing import gl_info, machine, where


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


def run(repeat: int) -> dict[str, Any]:
    """Vertex-stage cost on a 1M-vertex mesh under the specialised program and the ubershader."""
    from renderer.gl import GLRenderer

    renderer = GLRenderer()
    rows = []
    for name, doc in _specialise_docs().items():
        scene = to_render_scene(parse_scene(doc))
        spec = statistics.median(
            hooks.time_vertex_stage(renderer, scene, ubershader=False, repeat=repeat)
        )
        uber = statistics.median(
            hooks.time_vertex_stage(renderer, scene, ubershader=True, repeat=repeat)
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


def format_report(r: dict[str, Any]) -> str:
    lines = [f"toonlit bench specialise ({where(r)})"]
    lines.append(f"  vertex stage (transform feedback), median over {r['runs']} passes:")
    for row in r["rows"]:
        lines.append(
            f"  {row['scene']:<22} {row['vertices']} vertices: specialised {row['specialised_ms']:.1f} ms, "
            f"ubershader {row['ubershader_ms']:.1f} ms, ratio {row['ratio']:.3f}"
        )
    lines.append(f"  goal: 1-light specialised <= {r['goal_ratio_1_light']}x the ubershader")
    return "\n".join(lines)
