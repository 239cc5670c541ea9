"""Named scene documents shared by the GPU-against-CPU tests: the hard cases of
test_hard_cases.py and the examples."""

from __future__ import annotations

import json
from typing import Any

from tests.conftest import EXAMPLES

CAM = {"eye": [0.0, 0.0, 0.0], "target": [0.0, 0.0, -1.0], "up": [0.0, 1.0, 0.0]}
WHITE = [255, 255, 255, 255]


def _tri(p: list[float], n: list[float]) -> dict[str, Any]:
    q = [p, [p[0] + 1e-3, p[1], p[2]], [p[0], p[1] + 1e-3, p[2]]]
    return {"arrays": {"positions": q, "normals": [n, n, n]}}


def _doc(
    mesh: dict[str, Any], lights: list[dict[str, Any]], channel: dict[str, Any], **extra: Any
) -> dict[str, Any]:
    return {
        "mesh": mesh,
        "camera": CAM,
        "image": {"width": 8, "height": 8},
        "lights": [{"space": "view", **light} for light in lights],
        "channels": {"color0": {"lighting": True, **channel}},
        **extra,
    }


SPHERE = {"builtin": "sphere", "detail": 3}
FAR_CAM = {"eye": [0.0, 0.0, 4.0]}

HARD_CASES: dict[str, dict[str, Any]] = {
    "vertex_at_light": _doc(
        _tri([0.0, 0.0, -2.0], [0.0, 0.0, 1.0]),
        [{"kind": "point", "position": [0.0, 0.0, -2.0]}],
        {"diffuse": "clamp", "attenuation": "spot"},
    ),
    "zero_normal": _doc(
        _tri([0.0, 0.0, -2.0], [0.0, 0.0, 0.0]),
        [{"kind": "point", "position": [0.0, 0.0, 0.0]}],
        {"diffuse": "signed", "attenuation": "specular"},
    ),
    "all_zero_k": _doc(
        {
            "arrays": {
                "positions": [[0.0, 0.0, -1.0], [0.0, 5.0, 0.0], [1.0, 0.0, -1.0]],
                "normals": [[0.0, 0.0, 1.0]] * 3,
            }
        },
        [
            {
                "kind": "spot",
                "position": [0.0, 0.0, 0.0],
                "direction": [0.0, 0.0, -1.0],
                "spot": {"cutoff": 30.0, "fn": "cos"},
                "k": [0.0, 0.0, 0.0],
            }
        ],
        {"diffuse": "none", "attenuation": "spot"},
    ),
    "vanishing_denominator": _doc(
        {
            "arrays": {
                "positions": [[0.0, 0.0, -1.0], [0.0, 0.0, -2.0], [0.0, 0.0, -0.5]],
                "normals": [[0.0, 0.0, 1.0]] * 3,
            }
        },
        [
            {
                "kind": "spot",
                "position": [0.0, 0.0, 0.0],
                "direction": [0.0, 0.0, -1.0],
                "k": [1.0, -1.0, 0.0],
            }
        ],
        {"diffuse": "none", "attenuation": "spot"},
        registers={"ambient0": [100, 100, 100, 255]},
    ),
    "shininess_zero": _doc(
        {
            "arrays": {
                "positions": [[0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [0.0, 1.0, -1.0]],
                "normals": [[0.0, 0.0, -1.0], [0.0, 0.6, 0.8], [0.0, 0.6, 0.8]],
            }
        },
        [{"kind": "specular", "direction": [0.0, -1.0, -1.0], "shininess": 0.0}],
        {"diffuse": "none", "attenuation": "specular"},
    ),
    "flat_spot_saturating": _doc(
        _tri([0.0, 0.0, -1.0], [0.0, 0.0, 1.0]),
        [
            {
                "kind": "spot",
                "position": [0.0, 0.0, 0.0],
                "direction": [0.0, 0.0, -1.0],
                "color": [64, 64, 64, 255],
                "spot": {"cutoff": 30.0, "fn": "flat"},
            }
        ],
        {"diffuse": "none", "attenuation": "spot"},
        registers={"material0": [200, 100, 7, 255]},
    ),
    "signed_cancels_ambient": _doc(
        _tri([0.0, 0.0, -1.0], [0.0, 0.0, -1.0]),
        [{"kind": "point", "position": [0.0, 0.0, 0.0], "color": [128, 128, 128, 255]}],
        {"diffuse": "signed", "attenuation": "none"},
        registers={"ambient0": [128, 128, 128, 255]},
    ),
    "eight_saturating": _doc(
        _tri([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        [{"kind": "point", "position": [float(i), 0.0, 5.0]} for i in range(8)],
        {"diffuse": "none", "attenuation": "none"},
        registers={"material0": [10, 20, 30, 255]},
    ),
    "far_light_huge_k2": _doc(
        {
            "arrays": {
                "positions": [[1e6, 0.0, 0.0], [1e6, 1.0, 0.0], [1e6, 0.0, 1.0]],
                "normals": [[1.0, 0.0, 0.0]] * 3,
            }
        },
        [
            {
                "kind": "spot",
                "position": [1e7, 0.0, 0.0],
                "direction": [-1.0, 0.0, 0.0],
                "k": [1.0, 0.0, 1e6],
            }
        ],
        {"diffuse": "clamp", "attenuation": "spot"},
        registers={"ambient0": [77, 77, 77, 255]},
    ),
    "denormal": _doc(
        {
            "arrays": {
                "positions": [[0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [0.0, 1.0, -1.0]],
                "normals": [[1e-310, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]],
            }
        },
        # a light a denormal away from vertex 0: "on the vertex" (and 0 in float32)
        [{"kind": "point", "position": [5e-324, 0.0, -1.0]}],
        {"diffuse": "clamp", "attenuation": "spot"},
    ),
    "colour_255_repeat": _doc(
        _tri([0.0, 0.0, -1.0], [0.0, 0.0, 1.0]),
        [{"kind": "point", "position": [0.0, 0.0, 0.0]}],
        {"diffuse": "none", "attenuation": "none"},
        texgens=[{"source": "color0"}],
        textures=[{"rows": [[[0, 0, 0, 255], [255, 255, 255, 255]]], "wrap": "repeat"}],
    ),
    # lit spheres: thousands of vertices through every diffuse and attenuation function
    "sphere_spot_signed": {
        "mesh": SPHERE,
        "camera": FAR_CAM,
        "lights": [
            {
                "kind": "spot",
                "position": [1.0, 1.5, 2.0],
                "direction": [-1.0, -1.5, -2.0],
                "spot": {"cutoff": 35.0, "fn": "ring2"},
                "distance": {"ref_distance": 2.0, "ref_brightness": 0.4, "fn": "steep"},
            },
            {"kind": "directional", "direction": [1.0, 0.2, 0.3]},
        ],
        "channels": {
            "color0": {"lighting": True, "diffuse": "signed", "attenuation": "spot"},
            "alpha0": {"lighting": True, "diffuse": "clamp", "attenuation": "none"},
        },
        "registers": {"ambient0": [90, 60, 30, 40]},
    },
    "sphere_specular": {
        "mesh": SPHERE,
        "camera": FAR_CAM,
        "lights": [
            {"kind": "specular", "direction": [-1.0, -1.0, -1.0], "shininess": 30.0},
            {"kind": "point", "position": [0.0, 2.0, 2.0], "color": [255, 0, 128, 60]},
        ],
        "channels": {
            "color1": {
                "lighting": True,
                "lights": [0, 1],
                "diffuse": "none",
                "attenuation": "specular",
            },
            "alpha1": {
                "lighting": True,
                "lights": [1],
                "diffuse": "signed",
                "attenuation": "spot",
                "material_source": "register",
            },
        },
    },
}


def examples() -> dict[str, dict[str, Any]]:
    return {p.stem: json.loads(p.read_text()) for p in sorted(EXAMPLES.glob("*.json"))}
