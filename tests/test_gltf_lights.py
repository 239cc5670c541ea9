"""gltf_lights: KHR_lights_punctual lights as GX lights. Expected values come from the
extension's formulas written here (not from renderer/gltf/lights.py's own)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from renderer.gltf import lights
from schemas.boundary import to_render_scene
from schemas.parse import SceneInvalid, parse_scene
from tests.gltf_builder import Builder


def spec_cone(x: np.ndarray, inner: float, outer: float) -> np.ndarray:
    """KHR_lights_punctual's spot attenuation: its reference implementation."""
    scale = 1.0 / max(0.001, math.cos(inner) - math.cos(outer))
    offset = -math.cos(outer) * scale
    t = np.clip(x * scale + offset, 0.0, 1.0)
    return t * t


def spec_range(d: np.ndarray, rng: float) -> np.ndarray:
    return np.clip(1.0 - (d / rng) ** 4, 0.0, 1.0) / (d * d)


@pytest.mark.parametrize(
    ("inner", "outer", "bound"),
    [(0.0, math.pi / 4, 0.1), (math.pi / 8, math.pi / 4, 0.13), (math.pi / 6, math.pi / 3, 0.13), (0.0, math.pi / 12, 0.13)],
)  # fmt: skip
def test_the_spot_fit_follows_the_cone_within_its_reported_error(
    inner: float, outer: float, bound: float
) -> None:
    a, err = lights.spot_fit(inner, outer)
    x = np.linspace(0.0, 1.0, 2001)
    gx = np.maximum(0.0, a[0] + a[1] * x + a[2] * x * x)  # semantics.md section 4
    measured = float(np.abs(gx - spec_cone(x, inner, outer)).max())
    assert measured <= err + 1e-3 and err <= bound
    # dark outside the cone, lit on its axis
    assert gx[x < math.cos(outer) - 0.1].max() <= bound
    assert abs(gx[-1] - 1.0) <= bound


def test_the_distance_fit_is_the_inverse_square_law_without_a_range() -> None:
    for scale in (0.01, 1.0, 250.0):
        k, err = lights.distance_fit(scale, None)
        d = np.linspace(0.05, 50.0, 500)
        gx = 1.0 / (k[0] + k[1] * d + k[2] * d * d)
        np.testing.assert_allclose(gx, scale / (d * d), rtol=1e-12)
        assert err == 0.0


def test_the_distance_fit_with_a_range_stays_within_its_reported_error() -> None:
    k, err = lights.distance_fit(1.0, 10.0)
    d = np.linspace(0.025, 10.0, 4000)
    gx = np.clip(1.0 / (k[0] + k[1] * d + k[2] * d * d), 0.0, 1.0)
    want = np.clip(spec_range(d, 10.0), 0.0, 1.0)
    assert float(np.abs(gx - want).max()) <= err + 2e-3 and err <= 0.02


def _lit_file(kind: str = "directional", **light: Any) -> dict[str, Any]:
    """A quad facing +y (up) and one light 2 above it, shining down (its node turned so that
    its -Z points along -y)."""
    b = Builder()
    quad = np.array([[-1, 0, 1], [1, 0, 1], [1, 0, -1], [-1, 0, -1]], dtype=np.float32)
    normals = np.tile(np.float32([0, 1, 0]), (4, 1))
    b.mesh(
        [
            {
                "attributes": {"POSITION": b.accessor(quad), "NORMAL": b.accessor(normals)},
                "indices": b.accessor(np.array([0, 1, 2, 0, 2, 3], dtype=np.uint32)),
            }
        ]
    )
    s = math.sqrt(0.5)
    b.doc["nodes"].append(
        {
            "translation": [0.0, 2.0, 0.0],
            "rotation": [-s, 0.0, 0.0, s],  # -90 degrees about x: -Z turns to -Y
            "extensions": {"KHR_lights_punctual": {"light": 0}},
        }
    )
    b.doc["scenes"][0]["nodes"].append(len(b.doc["nodes"]) - 1)
    b.doc["extensions"] = {"KHR_lights_punctual": {"lights": [{"type": kind, **light}]}}
    b.doc["extensionsUsed"] = ["KHR_lights_punctual"]
    return b.gltf()


def test_the_files_directional_light_is_placed_by_its_node() -> None:
    doc = _lit_file("directional", color=[1.0, 0.5, 0.25], intensity=0.5)
    scene = to_render_scene(parse_scene({"mesh": {"gltf": doc}, "gltf_lights": True}))
    (light,) = scene.lights
    assert light.kind == "directional"
    # exposure: the brightest light is full scale (max(1, 0.5) = 1): 255 x colour x 0.5
    assert light.color == (round(127.5), round(63.75), round(31.875), 255)
    # it shines down (-y in world); every channel without a mask takes it
    view = scene.camera.view
    down = view[:3, :3] @ np.array([0.0, -1.0, 0.0])
    np.testing.assert_allclose(light.direction, -down / np.linalg.norm(down), atol=1e-9)
    assert scene.channels[0].lights == (0,)
    # without gltf_lights, the file's light is named in a warning and the scene's light is used
    plain = to_render_scene(parse_scene({"mesh": {"gltf": doc}}))
    assert any("gltf_lights: true uses them" in w for w in plain.warnings)


def test_a_point_light_falls_off_as_the_inverse_square_law() -> None:
    doc = _lit_file("point", intensity=8.0)
    scene = to_render_scene(parse_scene({"mesh": {"gltf": doc}, "gltf_lights": True}))
    (light,) = scene.lights
    # exposure: 8 cd at 2 from the box centre is 2 lux, the brightest: E = 1/2
    e_i = 0.5 * 8.0
    assert light.k == (0.0, 0.0, pytest.approx(1.0 / e_i))
    for d in (0.5, 2.0, 3.0):
        att = 1.0 / (light.k[0] + light.k[1] * d + light.k[2] * d * d)
        assert att == pytest.approx(e_i / d**2)


def test_the_file_lights_light_the_render(gl: Any) -> None:
    doc = _lit_file("directional")
    scene = to_render_scene(
        parse_scene(
            {
                "mesh": {"gltf": doc},
                "gltf_lights": True,
                "camera": {"eye": [0, 3, 0.01], "target": [0, 0, 0]},
                "image": {"width": 32, "height": 32},
            }
        )
    )
    img = np.asarray(gl.render(scene).images["final"])
    # straight down onto an up-facing quad: full diffuse, the default material white
    assert img[16, 16].tolist() == [255, 255, 255, 255]


def test_lights_beside_gltf_lights_are_refused_naming_both() -> None:
    doc = _lit_file()
    with pytest.raises(SceneInvalid) as exc:
        parse_scene({"mesh": {"gltf": doc}, "gltf_lights": True, "lights": []})
    assert [e["loc"] for e in exc.value.errors] == [["gltf_lights"], ["lights"]]
    with pytest.raises(SceneInvalid) as exc:
        parse_scene({"mesh": {"builtin": "cube"}, "gltf_lights": True})
    assert [e["loc"] for e in exc.value.errors] == [["gltf_lights"]]
    # a look takes the file's lights (its own default light is not added)
    looked = parse_scene({"mesh": {"gltf": doc}, "gltf_lights": True, "look": {"kind": "cel"}})
    assert looked.channels.color1.attenuation == "spot"
    assert len(to_render_scene(looked).lights) == 1


def test_a_cone_narrower_than_the_fits_grid_is_fitted_not_a_500() -> None:
    """outerConeAngle 1e-6 (a cone far narrower than the fit's 1/1000 samples): still fitted,
    and the light renders with a warning about its error, never an internal error."""
    doc = _lit_file("spot", spot={"outerConeAngle": 1e-6, "innerConeAngle": 0.0}, range=1e-9)
    scene = to_render_scene(parse_scene({"mesh": {"gltf": doc}, "gltf_lights": True}))
    (light,) = scene.lights
    assert all(math.isfinite(x) for x in light.a)
    assert any("GX fit differs" in w for w in scene.warnings)


@pytest.mark.parametrize(
    "root",
    [{"lights": {"0": {}}}, {"lights": "no"}, "no", {"lights": [{"type": "area"}]}, {"lights": []}],
)
def test_a_malformed_lights_extension_is_a_422_naming_it(root: Any) -> None:
    from renderer.errors import MeshError

    doc = _lit_file()
    doc["extensions"]["KHR_lights_punctual"] = root
    with pytest.raises(MeshError) as exc:
        to_render_scene(parse_scene({"mesh": {"gltf": doc}, "gltf_lights": True}))
    assert "KHR_lights_punctual" in exc.value.loc
