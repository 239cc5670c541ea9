"""The scene document: defaults, bounds (semantics.md section 9), cross-field rules, boundary."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from renderer.errors import SceneError
from schemas.boundary import to_render_scene
from schemas.parse import SceneInvalid, parse_scene

MESH = {"builtin": "cube"}


def errors(doc: dict[str, Any] | str) -> list[dict[str, Any]]:
    with pytest.raises(SceneInvalid) as exc:
        parse_scene(doc)
    return exc.value.errors


def locs(doc: dict[str, Any] | str) -> list[list[str | int]]:
    return [e["loc"] for e in errors(doc)]


def test_only_mesh_is_required_and_defaults_follow_the_spec() -> None:
    s = parse_scene({"mesh": MESH})
    assert s.camera is None
    assert (s.image.width, s.image.height, s.image.background, s.image.cull) == (
        512,
        512,
        [0, 0, 0, 0],
        "none",
    )
    assert len(s.lights) == 1 and s.lights[0].kind == "directional"
    assert s.lights[0].direction == [-1.0, -1.0, -1.0]
    assert s.channels.color0.lighting is True
    assert [s.channels.alpha0.lighting, s.channels.color1.lighting, s.channels.alpha1.lighting] == [
        False
    ] * 3
    for ch in (s.channels.color0, s.channels.alpha1):
        assert (ch.material_source, ch.ambient_source, ch.diffuse, ch.attenuation) == (
            "register",
            "register",
            "clamp",
            "spot",
        )
    assert s.registers.material0 == [255, 255, 255, 255] and s.registers.ambient0 == [0, 0, 0, 255]
    assert (s.accuracy, s.lighting_rate) == ("hardware", "vertex")
    assert (
        s.outputs.images == ["final"]
        and s.outputs.vertices is True
        and s.outputs.vertex_detail is False
    )
    light = parse_scene(
        {"mesh": MESH, "lights": [{"kind": "spot", "position": [0, 0, 1], "direction": [0, 0, -1]}]}
    ).lights[0]
    assert (light.spot.cutoff, light.spot.fn) == (30.0, "off")
    assert (light.distance.ref_distance, light.distance.ref_brightness, light.distance.fn) == (
        1.0,
        0.5,
        "off",
    )
    assert (
        light.shininess == 16.0 and light.space == "world" and light.color == [255, 255, 255, 255]
    )


def test_channel_lights_default_to_every_light() -> None:
    lights = [{"kind": "point", "position": [0, 0, i]} for i in range(3)]
    scene = to_render_scene(
        parse_scene({"mesh": MESH, "lights": lights, "channels": {"color1": {"lighting": True}}})
    )
    assert scene.channels[0].lights == (0, 1, 2)
    assert scene.channels[2].lights == (0, 1, 2)


def test_mask_is_ascending() -> None:
    lights = [{"kind": "point", "position": [0, 0, i]} for i in range(3)]
    scene = to_render_scene(
        parse_scene({"mesh": MESH, "lights": lights, "channels": {"color0": {"lights": [2, 0]}}})
    )
    assert scene.channels[0].lights == (0, 2)


@pytest.mark.parametrize(
    ("doc", "loc", "msg"),
    [
        ({"mesh": MESH, "camra": {}}, ["camra"], "unknown field 'camra': did you mean 'camera'?"),
        (
            {"mesh": {"builtin": "cube", "detial": 2}},
            ["mesh", "detial"],
            "unknown field 'detial': did you mean 'detail'?",
        ),
        (
            {
                "mesh": MESH,
                "lights": [{"kind": "point", "position": [0, 0, 1], "colour": [1, 2, 3, 4]}],
            },
            ["lights", 0, "colour"],
            "unknown field 'colour': did you mean 'color'?",
        ),
        (
            {"mesh": MESH, "channels": {"color0": {"lighting": True, "difuse": "clamp"}}},
            ["channels", "color0", "difuse"],
            "unknown field 'difuse': did you mean 'diffuse'?",
        ),
        (
            {"mesh": MESH, "stages": [{"color": {"a": "prev", "zz": "one"}}]},
            ["stages", 0, "color", "zz"],
            "unknown field 'zz'; the fields here are a, b, bias, c, d, scale",
        ),
    ],
)
def test_unknown_fields_are_refused(doc: dict[str, Any], loc: list[Any], msg: str) -> None:
    """Named at their place, with the field meant when one is close (a typo), else the fields
    that exist there."""
    errs = errors(doc)
    assert errs[0]["loc"] == loc
    assert errs[0]["msg"] == msg


def _light(**kw: Any) -> dict[str, Any]:
    return {
        "mesh": MESH,
        "lights": [{"kind": "spot", "position": [0, 0, 1], "direction": [0, 0, -1], **kw}],
    }


@pytest.mark.parametrize(
    ("doc", "loc"),
    [
        ({"mesh": MESH, "image": {"width": 4097}}, ["image", "width"]),
        ({"mesh": MESH, "image": {"height": 0}}, ["image", "height"]),
        ({"mesh": MESH, "image": {"background": [0, 0, 0, 256]}}, ["image", "background", 3]),
        ({"mesh": MESH, "image": {"background": [0, 0, 0]}}, ["image", "background"]),
        ({"mesh": MESH, "registers": {"material0": [1.5, 0, 0, 0]}}, ["registers", "material0", 0]),
        ({"mesh": MESH, "registers": {"ambient1": [-1, 0, 0, 0]}}, ["registers", "ambient1", 0]),
        ({"mesh": MESH, "lights": [{"kind": "point", "position": [0, 0, 1]}] * 9}, ["lights"]),
        ({"mesh": MESH, "texgens": [{}] * 9}, ["texgens"]),
        ({"mesh": MESH, "stages": [{"preset": "passclr"}] * 9}, ["stages"]),
        ({"mesh": MESH, "textures": [{"rows": [[[0, 0, 0, 0]]]}] * 9}, ["textures"]),
        (_light(position=[1e7, 1e7, 0]), ["lights", 0, "position"]),
        (_light(direction=[0, 0, 0]), ["lights", 0, "direction"]),
        (_light(spot={"cutoff": 0}), ["lights", 0, "spot", "cutoff"]),
        (_light(spot={"cutoff": 90.5}), ["lights", 0, "spot", "cutoff"]),
        (_light(distance={"ref_distance": 0}), ["lights", 0, "distance", "ref_distance"]),
        (_light(distance={"ref_brightness": 1.0}), ["lights", 0, "distance", "ref_brightness"]),
        (_light(distance={"ref_brightness": 0.0}), ["lights", 0, "distance", "ref_brightness"]),
        (_light(a=[2e6, 0, 0]), ["lights", 0, "a", 0]),
        (_light(k=[0, 0, -1.5e6]), ["lights", 0, "k", 2]),
        (_light(spot={"fn": "sharpish"}), ["lights", 0, "spot", "fn"]),
        ({"mesh": {"builtin": "sphere", "detail": 9}}, ["mesh", "detail"]),
        (
            {"mesh": {"arrays": {"positions": [[0, 0, 0], [1, 0, 0], [2e6, 0, 0]]}}},
            ["mesh", "arrays", "positions", 2],
        ),
        ({"mesh": MESH, "camera": {"fov_y": 180}}, ["camera", "fov_y"]),
        (
            {"mesh": MESH, "stages": [{"preset": "passclr", "color": {"scale": 3}}]},
            ["stages", 0, "color", "scale"],
        ),
        (
            {"mesh": MESH, "stages": [{"preset": "passclr", "color": {"bias": 0.25}}]},
            ["stages", 0, "color", "bias"],
        ),
        (
            {"mesh": MESH, "textures": [{"rows": [[[0, 0, 0, 0]] * 1025]}], "texgens": [{}]},
            ["textures", 0, "rows", 0],
        ),
        ({"mesh": MESH, "outputs": {"images": ["final", "depth"]}}, ["outputs", "images", 1]),
    ],
)
def test_bounds_name_the_field(doc: dict[str, Any], loc: list[Any]) -> None:
    assert loc in locs(doc)


def test_non_finite_numbers_are_refused() -> None:
    assert ["camera", "eye", 0] in locs(
        '{"mesh": {"builtin": "cube"}, "camera": {"eye": [NaN, 0, 3]}}'
    )
    assert ["lights", 0, "position", 1] in locs(
        '{"mesh": {"builtin": "cube"}, "lights": [{"kind": "point", "position": [0, Infinity, 3]}]}'
    )


def test_strings_are_not_numbers() -> None:
    assert ["image", "width"] in locs({"mesh": MESH, "image": {"width": "512"}})
    assert ["outputs", "vertices"] in locs({"mesh": MESH, "outputs": {"vertices": "yes"}})


@pytest.mark.parametrize(
    ("doc", "loc", "text"),
    [
        (
            {
                "mesh": MESH,
                "lights": [{"kind": "point", "position": [0, 0, 1]}],
                "channels": {"color0": {"lights": [0, 3]}},
            },
            ["channels", "color0", "lights", 1],
            "light 3 is not in lights",
        ),
        (
            {"mesh": MESH, "channels": {"alpha1": {"lights": [0, 0]}}},
            ["channels", "alpha1", "lights"],
            "unique",
        ),
        (
            {
                "mesh": MESH,
                "stages": [{"texgen": 1, "texture": 0}],
                "texgens": [{}],
                "textures": [{"rows": [[[0, 0, 0, 0]]]}],
            },
            ["stages", 0, "texgen"],
            "texgen 1 is not in texgens",
        ),
        (
            {"mesh": MESH, "stages": [{"preset": "replace"}], "texgens": [{}]},
            ["stages", 0, "texture"],
            "texture 0 is not in textures (which has 0); texture 0 is the default, needed "
            "because the stage reads its texture (preset 'replace' reads it in its colour op)",
        ),
        (
            {"mesh": MESH, "stages": [{"preset": "passclr", "alpha": {"d": "texture"}}]},
            ["stages", 0, "texgen"],
            "texgen 0 is the default, needed because the stage reads its texture (alpha.d is "
            "'texture')",
        ),
        (
            {"mesh": MESH, "textures": [{"rows": [[[0, 0, 0, 0]]]}]},
            ["texgens"],
            "give at least one texgen",
        ),
        (
            {
                "mesh": MESH,
                "texgens": [{}],
                "textures": [{"rows": [[[0, 0, 0, 0], [1, 1, 1, 1]], [[2, 2, 2, 2]]]}],
            },
            ["textures", 0, "rows", 1],
            "ragged rows: row 1 has 1 texel, row 0 has 2",
        ),
        (
            {
                "mesh": {
                    "arrays": {"positions": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "indices": [0, 1, 3]}
                }
            },
            ["mesh", "arrays", "indices", 2],
            "out of range",
        ),
        (
            {
                "mesh": {
                    "arrays": {
                        "positions": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                        "normals": [[0, 0, 1]],
                    }
                }
            },
            ["mesh", "arrays", "normals"],
            "has 1 entries",
        ),
        (
            {
                "mesh": MESH,
                "textures": [{"rows": [[[0, 0, 0, 0], [1, 1, 1, 1]], [[0, 0, 0, 0]]]}],
                "texgens": [{}],
            },
            ["textures", 0, "rows", 1],
            "ragged",
        ),
        (
            {"mesh": MESH, "camera": {"eye": [1, 2, 3], "target": [1, 2, 3]}},
            ["camera", "eye"],
            "eye equals target",
        ),
        (
            {"mesh": MESH, "camera": {"eye": [0, 5, 0], "up": [0, 2, 0]}},
            ["camera", "up"],
            "parallel",
        ),
        ({"mesh": MESH, "camera": {"near": 10, "far": 5}}, ["camera", "near"], "less than far"),
        (
            {"mesh": MESH, "lights": [{"kind": "spot", "direction": [0, 0, 1]}]},
            ["lights", 0, "position"],
            "needs a position",
        ),
        (
            {"mesh": MESH, "lights": [{"kind": "directional"}]},
            ["lights", 0, "direction"],
            "needs a direction",
        ),
        ({"mesh": {"builtin": "cube", "glb": "AAAA"}}, ["mesh"], "exactly one"),
        ({"mesh": {"file": "model.glb"}}, ["mesh", "file"], "command line only"),
        (
            {"mesh": MESH, "textures": [{"mesh_image": 0}], "texgens": [{}]},
            ["textures", 0, "mesh_image"],
            "not a glTF",
        ),
        (
            {"mesh": MESH, "stages": [{"preset": "passclr", "alpha": {"d": "raster_alpha"}}]},
            ["stages", 0, "alpha", "d"],
            "colour-op",
        ),
    ],
)
def test_cross_field_rules(doc: dict[str, Any], loc: list[Any], text: str) -> None:
    errs = errors(doc)
    match = [e for e in errs if e["loc"] == loc]
    assert match, errs
    assert text in match[0]["msg"]


def test_mesh_file_allowed_on_the_command_line() -> None:
    assert parse_scene({"mesh": {"file": "m.glb"}}, allow_file=True).mesh.file == "m.glb"


def test_malformed_json_is_flagged() -> None:
    with pytest.raises(SceneInvalid) as exc:
        parse_scene(b'{"mesh": ')
    assert exc.value.malformed


def test_deeply_nested_json_is_refused_cleanly() -> None:
    deep = '{"mesh": {"gltf": ' + "[" * 20000 + "]" * 20000 + "}}"
    with pytest.raises(SceneInvalid):
        parse_scene(deep)


def test_preset_coefficients_beyond_the_bound_name_the_preset() -> None:
    doc = parse_scene(_light(spot={"cutoff": 0.01, "fn": "sharp"}))
    with pytest.raises(SceneError) as exc:
        to_render_scene(doc)
    assert exc.value.loc == ("lights", 0, "spot")
    assert "beyond the bound" in exc.value.msg


def test_boundary_fills_registers_and_stages() -> None:
    scene = to_render_scene(
        parse_scene(
            _light(
                spot={"cutoff": 60.0, "fn": "cos"},
                distance={"ref_distance": 2.0, "ref_brightness": 0.5, "fn": "steep"},
            )
        )
    )
    light = scene.lights[0]
    assert light.a == pytest.approx((-1.0, 2.0, 0.0))
    assert light.k == pytest.approx((1.0, 0.0, 0.25))
    assert len(scene.stages) == 1 and scene.stages[0].color.d == "raster"  # passclr
    assert scene.stages[0].texture is None
    tex = to_render_scene(
        parse_scene({"mesh": MESH, "texgens": [{}], "textures": [{"rows": [[[1, 2, 3, 4]]]}]})
    )
    assert (tex.stages[0].color.b, tex.stages[0].color.c, tex.stages[0].texture) == (
        "texture",
        "raster",
        0,
    )
    assert tex.textures[0].texels.tolist() == [[[1, 2, 3, 4]]]


def test_explicit_op_fields_override_the_preset() -> None:
    scene = to_render_scene(
        parse_scene({"mesh": MESH, "stages": [{"preset": "passclr", "color": {"scale": 2.0}}]})
    )
    op = scene.stages[0].color
    assert (op.a, op.b, op.c, op.d, op.scale, op.bias) == (
        "zero",
        "zero",
        "zero",
        "raster",
        2.0,
        0.0,
    )


def test_absent_camera_frames_the_mesh() -> None:
    scene = to_render_scene(
        parse_scene({"mesh": {"arrays": {"positions": [[10, 0, 0], [12, 0, 0], [10, 2, 0]]}}})
    )
    view = scene.camera.view
    centre = np.array([11.0, 1.0, 0.0, 1.0])
    assert (view @ centre)[:2] == pytest.approx([0.0, 0.0], abs=1e-9)  # centred
    radius = np.sqrt(2)
    dist = -(view @ centre)[2]
    assert dist == pytest.approx(radius / np.sin(np.radians(22.5)))
