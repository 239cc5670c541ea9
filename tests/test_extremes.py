"""Every numeric field of a scene that uses them all, at the extremes of its range (zero, signed
zero, subnormal, tiny, huge, the largest float): each answer is a 200 or a 422 problem naming
the field, never a 500, on /v1/render and /v1/shader; and `toonlit render` exits 0 or 2, never
with a traceback. A reference distance of 1e-300 once divided by an underflowed zero."""

from __future__ import annotations

import copy
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.http.app import create_app
from service.settings import Settings
from tests.helpers import toonlit

FULL: dict[str, Any] = {
    "mesh": {
        "arrays": {
            "positions": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
            "normals": [[0, 0, 1], [0, 0, 1], [0, 0, 1]],
            "uvs": [[0, 0], [1, 0], [0, 1]],
        }
    },
    "camera": {
        "eye": [0, 0, 3],
        "target": [0, 0, 0],
        "up": [0, 1, 0],
        "fov_y": 45.0,
        "near": 0.1,
        "far": 100.0,
        "ortho_height": 2.0,
    },
    "image": {"width": 8, "height": 8},
    "lights": [
        {
            "kind": "point",
            "position": [1, 1, 1],
            "distance": {"fn": "steep", "ref_distance": 1.0, "ref_brightness": 0.5},
        },
        {
            "kind": "spot",
            "position": [0, 2, 2],
            "direction": [0, -1, -1],
            "spot": {"fn": "sharp", "cutoff": 30.0},
            "distance": {"fn": "medium", "ref_distance": 1.0, "ref_brightness": 0.5},
        },
        {"kind": "specular", "direction": [0, 0, -1], "shininess": 16.0},
        {"kind": "directional", "direction": [-1, -1, -1], "a": [1.0, 0, 0], "k": [1.0, 0, 0]},
        {
            "kind": "point",
            "position": [1, 1, 1],
            "distance": {"fn": "gentle", "ref_distance": 1.0, "ref_brightness": 0.5},
        },
        {"kind": "spot", "position": [0, 2, 2], "direction": [0, -1, -1], "spot": {"fn": "cos"}},
    ],
    "channels": {
        "color0": {"lighting": True, "attenuation": "spot"},
        "alpha0": {"lighting": True, "attenuation": "specular", "lights": [2]},
    },
    "registers": {"material0": [255, 255, 255, 255], "ambient0": [10, 10, 10, 255]},
    "texgens": [
        {"source": "color0", "matrix": [[1, 0, 0], [0, 1, 0]]},
        {"source": "uv0", "matrix": [[1, 0, 0], [0, 1, 0]]},
    ],
    "textures": [{"rows": [[[0, 0, 0, 255], [255, 255, 255, 255]]]}],
    "stages": [
        {"preset": "modulate", "texgen": 0, "texture": 0, "raster": "pair0"},
        {"preset": "modulate", "texgen": 1, "texture": 0, "raster": "pair0"},
    ],
}
EXTREMES = [0.0, -0.0, 5e-324, -5e-324, 1e-300, 1e-170, 1e-38, 1e-7, 1.0, 89.9999999, 1e7]
EXTREMES += [1e38, 1e300, -1e300, 1.7976931348623157e308]


def _numeric_paths(x: Any, path: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _numeric_paths(v, (*path, k))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _numeric_paths(v, (*path, i))
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        yield path


def _with(path: tuple[Any, ...], value: float, base: dict[str, Any] = FULL) -> dict[str, Any]:
    doc = copy.deepcopy(base)
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return doc


PATHS = list(_numeric_paths(FULL))

# the fields of finished images and of glTF loading: outline, samples, frames, the automatic
# camera's direction, morph weights, an animation's time
SPHERE = {"builtin": "sphere", "detail": 1}
NEW_FIELDS: dict[str, dict[str, Any]] = {
    "turntable": {
        "mesh": SPHERE,
        "camera": {"fov_y": 45.0},
        "image": {"width": 8, "height": 8, "samples": 4},
        "outline": {"width": 2.0},
        "turntable": {"frames": 2, "elevation": 20.0, "azimuth": 0.0},
    },
    "screen_outline": {
        "mesh": SPHERE,
        "image": {"width": 8, "height": 8},
        "outline": {"width": 2.0, "method": "screen", "crease_angle": 60.0},
    },
    "hull_creases": {
        "mesh": {"builtin": "cube"},
        "image": {"width": 8, "height": 8},
        "outline": {"width": 2.0, "crease_angle": 60.0},
    },
    "views": {
        "mesh": SPHERE,
        "image": {"width": 8, "height": 8},
        "views": [{"azimuth": 30.0, "elevation": 10.0, "fov_y": 40.0}, {"eye": [0, 0, 3]}],
    },
}


def _gltf_docs() -> dict[str, dict[str, Any]]:
    from tests.test_gltf_features import _animated, _morph_model

    return {
        "morph": {
            "mesh": {"gltf": _morph_model(None, None).gltf(), "morph_weights": {"0": [0.5, 0.5]}},
            "image": {"width": 8, "height": 8},
        },
        "animation": {
            "mesh": {"gltf": _animated("CUBICSPLINE").gltf()},
            "animation": {"index": 0, "time": 0.5},
            "image": {"width": 8, "height": 8},
        },
    }


def _new_cases() -> list[tuple[str, tuple[Any, ...]]]:
    docs = {**NEW_FIELDS, **_gltf_docs()}
    skip = {"gltf", "arrays"}  # the model's own bytes are not scene fields
    return [
        (name, p)
        for name, base in docs.items()
        for p in _numeric_paths(base)
        if not skip & {x for x in p if isinstance(x, str)}
    ]


NEW_CASES = _new_cases()


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    with TestClient(
        create_app(Settings()), raise_server_exceptions=False, base_url="http://localhost"
    ) as c:
        yield c


def test_the_sweep_covers_every_kind_of_numeric_field() -> None:
    fields = {p[-1] for p in PATHS if isinstance(p[-1], str)}
    assert {
        "ref_distance",
        "ref_brightness",
        "cutoff",
        "shininess",
        "fov_y",
        "near",
        "far",
    } <= fields
    assert len(PATHS) > 60


@pytest.mark.parametrize("path", PATHS, ids=lambda p: ".".join(map(str, p)))
def test_every_extreme_is_a_200_or_a_named_422(client: TestClient, path: tuple[Any, ...]) -> None:
    for value in EXTREMES:
        doc = _with(path, value)
        for route in ("/v1/render", "/v1/shader"):
            r = client.post(route, json=doc)
            assert r.status_code in (200, 422), (route, path, value, r.text)
            if r.status_code == 422:
                errors = r.json()["errors"]
                assert errors and all(e["loc"] for e in errors), (route, path, value, r.text)


@pytest.mark.parametrize(
    ("base", "path"), NEW_CASES, ids=lambda c: ".".join(map(str, c)) if isinstance(c, tuple) else c
)
def test_every_extreme_of_a_new_field_is_a_200_or_a_named_4xx(
    client: TestClient, base: str, path: tuple[Any, ...]
) -> None:
    doc0 = {**NEW_FIELDS, **_gltf_docs()}[base]
    for value in EXTREMES:
        doc = _with(path, value, doc0)
        for route in ("/v1/render", "/v1/shader"):
            r = client.post(route, json=doc)
            assert r.status_code in (200, 413, 422), (route, path, value, r.text)
            if r.status_code != 200:
                errors = r.json()["errors"]
                assert errors and all(e["loc"] for e in errors), (route, path, value, r.text)


def test_the_new_field_sweep_reaches_them_all() -> None:
    fields = {p[-1] for _, p in NEW_CASES if isinstance(p[-1], str)}
    assert {
        "width",
        "samples",
        "frames",
        "elevation",
        "azimuth",
        "time",
        "index",
        "crease_angle",
    } <= fields
    assert any("morph_weights" in p for _, p in NEW_CASES)


@pytest.mark.parametrize(
    ("path", "value"),
    [
        (("lights", 0, "distance", "ref_distance"), 1e-300),  # steep: r * r underflows
        (("lights", 1, "distance", "ref_distance"), 1e-170),  # medium
        (("lights", 1, "spot", "cutoff"), 1e-7),  # 1 - cos(cutoff) is 0
        (("camera", "fov_y"), 5e-324),
    ],
)
def test_the_command_line_refuses_by_name(
    tmp_path: Path, path: tuple[Any, ...], value: float
) -> None:
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(_with(path, value)))
    r = toonlit("render", str(scene), "--out", str(tmp_path / "out"))
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert ".".join(str(p) for p in path[:2]) in r.stderr
