"""GLSL snapshots: the generated sources for a handful of keys, kept as data.

Regenerate with `make glsl-snapshots` (python -m tests.glsl_snapshots) and review the diff."""

from __future__ import annotations

import sys
from typing import Any

from renderer import shadergen
from renderer.shadergen import ShaderKey
from tests.conftest import EXAMPLES, ROOT

SNAPSHOT_DIR = ROOT / "tests" / "data" / "glsl"


def snapshot_keys() -> dict[str, ShaderKey]:
    import json

    from schemas.boundary import to_render_scene
    from schemas.parse import parse_scene

    def key(doc: dict[str, Any], uber: bool = False) -> ShaderKey:
        scene = to_render_scene(parse_scene(doc, allow_file=True), base_dir=EXAMPLES)
        return shadergen.make_key(scene, uber=uber)

    def ex(name: str, **override: Any) -> dict[str, Any]:
        return {**json.loads((EXAMPLES / f"{name}.json").read_text()), **override}

    one = {
        "mesh": {"builtin": "sphere", "detail": 1},
        "lights": [{"kind": "point", "position": [1, 1, 1]}],
    }
    return {
        "one_light_color0_hardware": key(one),
        "ramp_row_hardware": key(ex("ramp_row_by_register")),
        "eight_lights_fast": key(ex("eight_lights_knot", accuracy="fast")),
        "pixel_rate_hardware": key(ex("pixel_rate_cube")),
        "duck_reference": key(ex("textured_duck", accuracy="reference")),
        "ubershader_hardware": key(ex("specular_alpha0"), uber=True),
    }


def sources(key: ShaderKey) -> dict[str, str]:
    src = shadergen.generate(key)
    out = {"vert": src.vertex}
    if src.fragment is not None:
        out["frag"] = src.fragment
    return out


def main() -> int:
    SNAPSHOT_DIR.mkdir(parents=True, exist_ok=True)
    for name, key in snapshot_keys().items():
        for ext, text in sources(key).items():
            path = SNAPSHOT_DIR / f"{name}.{ext}"
            path.write_text(text)
            print(f"wrote {path.relative_to(ROOT)}")
        (SNAPSHOT_DIR / f"{name}.key.json").write_text(key.canonical() + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
