"""Golden images: scenes rendered in reference accuracy, compared within a stated tolerance.

Regenerate with `make goldens` (python -m tests.golden), then look at the PNGs before committing.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from tests.paths import ASSETS, EXAMPLES, ROOT

GOLDEN_DIR = ROOT / "tests" / "data" / "golden"
ARTIFACTS = ROOT / "tests" / "artifacts" / "golden"
SIZE = {"width": 192, "height": 192}

# Tolerance: a golden comes from rasterising the CPU reference's values, so only the
# rasteriser (coverage at edges, interpolation rounding at band edges) can move a pixel. Pixels
# that differ by more than MAX_DELTA in some channel may make up at most MAX_SHARE of the image.
MAX_DELTA = 8
MAX_SHARE = 0.01


def golden_scenes() -> dict[str, dict[str, Any]]:
    import json

    def ex(name: str, **override: Any) -> dict[str, Any]:
        doc = json.loads((EXAMPLES / f"{name}.json").read_text())
        image = {**doc.get("image", {}), **SIZE}
        return {
            **doc,
            "image": image,
            "accuracy": "reference",
            "outputs": {"images": ["final"], "vertices": False},
            **override,
        }

    return {
        "ramp_row_by_register": ex("ramp_row_by_register"),
        "back_lighting_signed": ex("back_lighting_signed"),
        "spot_presets": ex(
            "spot_presets", image={"width": 384, "height": 160, "background": [0, 0, 0, 255]}
        ),
        "specular_alpha0": ex("specular_alpha0"),
        "textured_duck": ex("textured_duck"),
        "pixel_rate_cube": ex("pixel_rate_cube"),
        "eight_lights_knot": ex("eight_lights_knot"),
        # real models through the glTF material path: each part its own texture and colour
        "milk_truck_materials": milk_truck(),
        # finished images (issue 15): an outline and 4x multisampling, exact shading inside
        "outlined_knot": {
            **ex("eight_lights_knot"),
            "image": {**SIZE, "samples": 4, "background": [250, 250, 245, 255]},
            "outline": {"color": [20, 10, 30, 255], "width": 2.0},
        },
        "outlined_milk_truck": {
            **milk_truck(),
            "image": {**SIZE, "samples": 4, "background": [235, 235, 240, 255], "cull": "material"},
            "outline": {"color": [30, 30, 40, 255], "width": 1.5},
        },
        # the screen-space method with creases: inner silhouettes, folds and the places where
        # one material meets another get ink too
        "screen_outlined_milk_truck": {
            **milk_truck(),
            "image": {**SIZE, "samples": 4, "background": [235, 235, 240, 255], "cull": "material"},
            "outline": {
                "color": [30, 30, 40, 255],
                "width": 1.5,
                "method": "screen",
                "crease_angle": 50.0,
            },
        },
        "rgb_cube_materials": {
            "mesh": {"file": str(ASSETS / "rgb_cube_with_primitives.gltf")},
            "camera": {"view": "three_quarter"},
            "image": {**SIZE, "cull": "material"},
            "channels": {"color0": {"lighting": True, "material_source": "gltf"}},
            "registers": {"ambient0": [60, 60, 60, 255]},
            "accuracy": "reference",
            "outputs": {"images": ["final"], "vertices": False},
        },
    }


def milk_truck(size: dict[str, int] | None = None) -> dict[str, Any]:
    """The Milk Truck toon-lit through its own materials: the body and wheel textures, the
    glass and trim colours, a three-band ramp driven by COLOR0 (README's picture, larger)."""
    return {
        "mesh": {"file": str(ASSETS / "CesiumMilkTruck.glb")},
        "camera": {"view": "three_quarter"},
        "image": {**(size or SIZE), "background": [235, 235, 240, 255], "cull": "material"},
        "lights": [{"kind": "directional", "direction": [-1.0, -1.5, -1.0]}],
        "channels": {"color0": {"lighting": True, "material_source": "gltf"}},
        "registers": {"ambient0": [70, 70, 80, 255]},
        "texgens": [{"source": "uv0"}, {"source": "color0"}],
        "textures": [
            {"material": "baseColor", "filter": "linear"},
            {"rows": [[[70, 70, 95, 255], [165, 165, 185, 255], [255, 255, 255, 255]]]},
        ],
        "stages": [
            {"preset": "replace", "texgen": 1, "texture": 1},
            {
                "texgen": 0,
                "texture": 0,
                "raster": "pair0",
                "color": {"a": "zero", "b": "texture", "c": "prev", "d": "zero"},
                "alpha": {"a": "zero", "b": "zero", "c": "zero", "d": "konst"},
                "konst": [0, 0, 0, 255],
            },
        ],
        "accuracy": "reference",
        "outputs": {"images": ["final"], "vertices": False},
    }


def render(doc: dict[str, Any], renderer: Any) -> np.ndarray:
    from schemas.boundary import to_render_scene
    from schemas.parse import parse_scene

    scene = to_render_scene(parse_scene(doc, allow_file=True), base_dir=EXAMPLES)
    return np.asarray(renderer.render(scene).images["final"])


def compare(name: str, actual: np.ndarray) -> tuple[bool, str]:
    from renderer.images import decode_image, encode_png

    path = GOLDEN_DIR / f"{name}.png"
    expected = decode_image(path.read_bytes(), (name,), max_size=4096)
    if expected.shape != actual.shape:
        ok, why = False, f"shape {actual.shape} != golden {expected.shape}"
        delta = None
    else:
        delta = np.abs(actual.astype(int) - expected.astype(int)).max(axis=2)
        share = float((delta > MAX_DELTA).mean())
        ok = share <= MAX_SHARE
        why = f"{share:.2%} of pixels differ by more than {MAX_DELTA} (allowed {MAX_SHARE:.0%})"
    if not ok:
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        (ARTIFACTS / f"{name}.actual.png").write_bytes(encode_png(actual))
        (ARTIFACTS / f"{name}.expected.png").write_bytes(encode_png(expected))
        if delta is not None:
            diff = np.zeros_like(actual)
            diff[..., 0] = np.clip(delta * 16, 0, 255)
            diff[..., 3] = 255
            (ARTIFACTS / f"{name}.diff.png").write_bytes(encode_png(diff))
        why += f"; wrote actual, expected and diff PNGs to {ARTIFACTS}"
    return ok, why


def readme_picture(renderer: Any) -> None:
    """docs/milk_truck.png, the glTF guide's real-model render (hardware accuracy)."""
    from renderer.images import encode_png

    doc = {**milk_truck({"width": 512, "height": 384}), "accuracy": "hardware"}
    path = ROOT / "docs" / "milk_truck.png"
    path.write_bytes(encode_png(render(doc, renderer)))
    print(f"wrote {path.relative_to(ROOT)} ({renderer.renderer})")


def main() -> int:
    from renderer.gl import GLRenderer
    from renderer.images import encode_png

    GOLDEN_DIR.mkdir(parents=True, exist_ok=True)
    renderer = GLRenderer()
    if "--readme" in sys.argv[1:]:
        readme_picture(renderer)
        renderer.release()
        return 0
    for name, doc in golden_scenes().items():
        path = GOLDEN_DIR / f"{name}.png"
        path.write_bytes(encode_png(render(doc, renderer)))
        print(f"wrote {path.relative_to(ROOT)} ({renderer.renderer})")
    renderer.release()
    return 0


if __name__ == "__main__":
    sys.exit(main())
