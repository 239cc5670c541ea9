"""The shader key and the GLSL generated from it (no GL needed, except the compile test)."""

from __future__ import annotations

import json
import re
from typing import Any

import pytest

from renderer import shadergen
from renderer.gl import GLRenderer
from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from tests.glsl_snapshots import SNAPSHOT_DIR, snapshot_keys, sources

BASE: dict[str, Any] = {
    "mesh": {"builtin": "sphere", "detail": 1},
    "lights": [
        {
            "kind": "spot",
            "position": [1, 2, 3],
            "direction": [-1, -2, -3],
            "spot": {"cutoff": 30, "fn": "cos"},
        },
        {"kind": "directional", "direction": [0, -1, 0]},
    ],
    "channels": {
        "color0": {"lights": [0], "diffuse": "clamp", "attenuation": "spot"},
        "alpha1": {"lighting": True, "lights": [1], "diffuse": "signed", "attenuation": "none"},
    },
    "texgens": [{"source": "color0"}],
    "textures": [{"rows": [[[0, 0, 0, 255], [255, 255, 255, 255]]]}],
}


def key(doc: dict[str, Any], **kw: Any) -> shadergen.ShaderKey:
    return shadergen.make_key(to_render_scene(parse_scene({**doc, **kw})))


def test_continuous_values_share_a_key() -> None:
    moved = json.loads(json.dumps(BASE))
    moved["lights"][0].update(
        position=[-5, 0, 9],
        direction=[0, 1, 0],
        color=[1, 2, 3, 4],
        spot={"cutoff": 70, "fn": "ring1"},
        distance={"fn": "steep"},
    )
    moved["lights"][1]["direction"] = [1, 1, 1]
    moved["registers"] = {"material0": [1, 2, 3, 4], "ambient1": [9, 9, 9, 9]}
    moved["textures"] = [{"rows": [[[9, 9, 9, 9]] * 16] * 4}]
    moved["camera"] = {"eye": [5, 5, 5], "fov_y": 20}
    moved["stages"] = [{"konst": [1, 2, 3, 4]}]
    assert key(moved) == key({**BASE, "stages": [{}]})
    assert key(moved).digest() == key({**BASE, "stages": [{}]}).digest()


def test_lights_in_no_mask_cost_nothing() -> None:
    """Six more lights that no channel's mask names: the same key, so the same program (no
    code, no recompile) as the scene without them."""
    more = json.loads(json.dumps(BASE))
    more["lights"] += [
        {"kind": "spot", "position": [1, 2, 3], "direction": [0, 0, -1]},
        {"kind": "point", "position": [0, 4, 0], "distance": {"fn": "steep"}},
        {"kind": "specular", "direction": [0, 0, -1], "shininess": 50},
    ] * 2
    assert key(more) == key(BASE)
    assert len(to_render_scene(parse_scene(more)).lights) == 8
    src = shadergen.generate(key(more))
    for text in (src.vertex, src.fragment or ""):
        assert set(re.findall(r"u_[PDAKC](\d)\b", text)) <= {"0", "1"}


@pytest.mark.parametrize(
    "change",
    [
        {"channels": {"color0": {"lights": [0, 1]}}},
        {"channels": {"color0": {"lights": [0], "diffuse": "signed"}}},
        {"channels": {"color0": {"lights": [0], "attenuation": "specular"}}},
        {"channels": {"color0": {"lights": [0], "material_source": "vertex"}}},
        {"texgens": [{"source": "color1"}]},
        {"textures": [{"rows": [[[0, 0, 0, 255]]], "filter": "linear"}]},
        {"textures": [{"rows": [[[0, 0, 0, 255]]], "wrap": "repeat"}]},
        {"textures": [{"rows": [[[0, 0, 0, 255]]], "texel_rule": "gl"}]},
        {"stages": [{"preset": "decal"}]},
        {"accuracy": "fast"},
        {"lighting_rate": "pixel"},
        {"outputs": {"images": ["final", "color0"]}},
    ],
)
def test_code_changing_fields_change_the_key(change: dict[str, Any]) -> None:
    assert key({**BASE, **change}) != key(BASE)


def test_lighting_off_drops_mask_diffuse_and_attenuation() -> None:
    a = key(
        BASE,
        channels={
            "color1": {"lighting": False, "lights": [0], "diffuse": "signed", "attenuation": "none"}
        },
    )
    b = key(
        BASE,
        channels={
            "color1": {
                "lighting": False,
                "lights": [1],
                "diffuse": "none",
                "attenuation": "specular",
                "ambient_source": "vertex",
            }
        },
    )
    assert a == b
    assert a.channels[2] == shadergen.ChannelKey(False, "register")


def test_key_fields_are_pinned() -> None:
    k = key(BASE)
    assert json.loads(k.canonical()) == {
        "channels": [
            {
                "lighting": True,
                "material_source": "register",
                "ambient_source": "register",
                "lights": [0],
                "diffuse": "clamp",
                "attenuation": "spot",
            },
            {
                "lighting": False,
                "material_source": "register",
                "ambient_source": "",
                "lights": [],
                "diffuse": "",
                "attenuation": "",
            },
            {
                "lighting": False,
                "material_source": "register",
                "ambient_source": "",
                "lights": [],
                "diffuse": "",
                "attenuation": "",
            },
            {
                "lighting": True,
                "material_source": "register",
                "ambient_source": "register",
                "lights": [1],
                "diffuse": "signed",
                "attenuation": "none",
            },
        ],
        "texgens": ["color0"],
        "textures": [{"index": 0, "filter": "nearest", "wrap": "clamp", "texel_rule": "seed"}],
        "stages": [
            {
                "texgen": 0,
                "texture": 0,
                "raster": "pair0",
                "color": ["zero", "texture", "raster", "zero", 0.0, 1.0],
                "alpha": ["zero", "texture", "raster", "zero", 0.0, 1.0],
            }
        ],
        "accuracy": "hardware",
        "lighting_rate": "vertex",
        "attributes": [],
        "images": ["final"],
    }


def test_unused_attributes_are_zeroed() -> None:
    duck_like = {
        "mesh": {
            "arrays": {
                "positions": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                "colors": [[1, 2, 3, 4]] * 3,
                "uvs": [[0, 0]] * 3,
            }
        }
    }
    assert key(duck_like).attributes == ()
    assert key(duck_like, channels={"color0": {"material_source": "vertex"}}).attributes == (
        "color0",
    )
    ramp = [{"rows": [[[0, 0, 0, 255]]]}]
    assert key(duck_like, texgens=[{"source": "uv0"}], textures=ramp).attributes == ("uv0",)
    # sampled by no stage: the texgen, and so the uv attribute, cannot change the image
    assert key(duck_like, texgens=[{"source": "uv0"}]).attributes == ()


def test_unused_texgens_cost_no_code_and_no_recompile() -> None:
    used = {**BASE, "stages": [{"texgen": 1, "texture": 0}]}
    texgens = [{"source": "uv0"}, {"source": "color1"}, {"source": "uv1"}]
    k = key(used, texgens=texgens)
    assert k.texgens == ("", "color1")  # texgen 0 zeroed, trailing texgen 2 dropped
    other = [{"source": "color0"}, {"source": "color1"}]
    assert key(used, texgens=other) == k  # changing an unused texgen never recompiles
    src = shadergen.generate(k)
    assert "v_tc1" in src.vertex and "v_tc0" not in src.vertex + src.fragment
    assert "v_tc2" not in src.vertex and "u_tm0_s" not in src.vertex
    # the texcoord0 image shows texgen 0, so asking for it keeps it
    assert key(used, texgens=texgens, outputs={"images": ["texcoord0"]}).texgens[0] == "uv0"
    # the capture program, which fills the dump, computes every texgen
    scene = to_render_scene(parse_scene({**used, "texgens": texgens}))
    capture = shadergen.make_key(scene, capture=True)
    assert capture.texgens == ("uv0", "color1", "uv1")
    assert capture.images == () and capture.lighting_rate == "vertex"
    assert shadergen.generate(capture).varyings[-3:] == ("v_tc0", "v_tc1", "v_tc2")


def test_one_light_one_channel_glsl_has_no_other_code() -> None:
    k = key(
        {
            "mesh": {"builtin": "cube"},
            "lights": [{"kind": "point", "position": [0, 0, 2]}] * 8,
            "channels": {"color0": {"lights": [5]}},
        }
    )
    src = shadergen.generate(k)
    for text in (src.vertex, src.fragment or ""):
        lights = set(re.findall(r"u_[PDAKC](\d)\b", text))
        assert lights <= {"5"}, lights
        assert "sum_alpha0" not in text and "sum_color1" not in text and "sum_alpha1" not in text
    assert "sum_color0" in src.vertex and "u_P5" in src.vertex
    assert src.vertex.count("safe_div(") == 2  # the helper and one spot term


def test_ubershader_key_holds_no_channel_state() -> None:
    scene = to_render_scene(parse_scene(BASE))
    uber = shadergen.make_key(scene, uber=True)
    other = to_render_scene(
        parse_scene({**BASE, "channels": {"color1": {"lighting": True, "diffuse": "none"}}})
    )
    assert uber == shadergen.make_key(other, uber=True)
    assert "u_mask" in shadergen.generate(uber).vertex


@pytest.mark.parametrize("name", sorted(snapshot_keys()))
def test_glsl_snapshot(name: str) -> None:
    k = snapshot_keys()[name]
    for ext, text in sources(k).items():
        path = SNAPSHOT_DIR / f"{name}.{ext}"
        assert path.read_text() == text, (
            f"{path} is stale: run `make glsl-snapshots` and review the diff"
        )
    assert (SNAPSHOT_DIR / f"{name}.key.json").read_text().strip() == k.canonical()


@pytest.mark.parametrize("name", sorted(snapshot_keys()))
def test_glsl_snapshot_compiles_on_the_gl_driver(gl: GLRenderer, name: str) -> None:
    k = snapshot_keys()[name]
    src = shadergen.generate(k)
    prog = gl.ctx.program(
        vertex_shader=(SNAPSHOT_DIR / f"{name}.vert").read_text(),
        fragment_shader=src.fragment and (SNAPSHOT_DIR / f"{name}.frag").read_text(),
        varyings=list(src.varyings),
    )
    assert prog.glo > 0
    del prog
    gl.ctx.gc()
