"""The scenes the benchmarks share: the standard scene and the preview page's first request."""

from __future__ import annotations

import json
from typing import Any

from renderer import shadergen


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


def preview_scene_doc() -> dict[str, Any]:
    """The preview page's first request: the demo scene with every image and the dump."""
    from service.http.ops import DEMO_SCENE

    doc: dict[str, Any] = json.loads(DEMO_SCENE.read_text())
    doc["outputs"] = {"images": list(shadergen.IMAGES), "vertices": True}
    return doc
