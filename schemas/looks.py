"""Looks: artist-level sugar, expanded into ordinary scene fields before validation.

`look: {"kind": "cel", ...}` becomes channels, registers, texgens, textures and stages (and,
with `light`, the lights), so a look is exactly the scene it expands to: answers return the
expansion (`scene.json`, `scene`), and it validates and renders as an ordinary scene.

The cel look lights COLOR1 with clamped diffuse and no attenuation by the look's `light` (one
white directional light), else the scene's lights, else one from the upper left in front; from
a white material register and an ambient of `ambient`, its lit red, R/255, is s into a ramp by
stops (the `bands`, default: `shadow` below 0.5 and white from 0.5). Then by `color`:

* `material` (default): the model in its own glTF materials: pair 0 carries each primitive's
  base colour times COLOR_0 (material_source gltf, colour and alpha), a stage multiplies it by
  the base-colour texture (the `baseColor` material slot, uv0), and the next by the band. The
  alpha is the material's, as its alphaMode says, so the body stays opaque on a transparent
  background and MASK / BLEND materials keep theirs.
* an RGBA colour: a flat-colour model, the colour times the band.
* `ramp`: the band's colour is the colour (the demo's colour-from-light ramp), alpha from the
  material.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Field

from schemas.base import RGBA8, Byte, Model, ShadowOptions, Vec3
from schemas.ramps import Ramp, without_soft_edges

# what a look writes: giving one of these beside a look is refused, naming both
LOOK_FIELDS = ("channels", "registers", "texgens", "textures", "stages")
DEFAULT_SHADOW = [170, 150, 200, 255]
# from the upper left, in front: about half of a three-quarter view in shadow
DEFAULT_LIGHT = [0.6, -0.7, -0.9]
# where the default bands turn from the shadow colour to white, as a lit value / 255
BAND_EDGE = 0.5
# the demo scene's four colours, from shadow to highlight
DEMO_COLOURS = ([38, 28, 70, 255], [98, 62, 140, 255], [214, 120, 150, 255], [255, 214, 170, 255])


class LookLight(Model):
    """The look's light with its space: camera-relative (view, the default) or fixed in the
    world."""

    direction: Vec3 = Field(
        default_factory=lambda: list(DEFAULT_LIGHT),
        description="where the light travels (as a directional light's `direction`)",
    )
    space: Literal["view", "world"] = Field(
        default="view",
        description="view: camera-relative (x right, y up, z towards the viewer), every view "
        "lit alike; world: fixed in the world",
    )


HIGHLIGHT_ROWS = 32  # the highlight texture's rows: t = the specular lobe, in 32 steps
HIGHLIGHT_SHININESS = 16.0


class LookHighlight(Model):
    """A specular band: where the specular lobe of the look's light (semantics.md, specular
    attenuation, shininess 16) passes 1 - size, `color` is added to the surface."""

    size: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)] = Field(
        default=0.2, description="how much of the lobe the band covers, 0-1 (larger: wider)"
    )
    color: RGBA8 = Field(
        default_factory=lambda: [255, 255, 255, 255],
        description="added to the surface's colour in the band (alpha kept)",
    )


RIM_TEXELS = 64  # the rim texture's texels: s = the normal's z, in 64 steps


class LookRim(Model):
    """A rim band: where the surface turns away from the viewer (the eye-space normal's z,
    the console's normal texgen, below `width`), `color` is added."""

    width: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)] = Field(
        default=0.3,
        description="the band's reach inwards from the silhouette, as the normal's z (0-1): "
        "through a perspective lens the silhouette's normals lean towards the viewer by the "
        "angle the model subtends, so a rim needs a larger width there than orthographically",
    )
    color: RGBA8 = Field(
        default_factory=lambda: [255, 255, 255, 255],
        description="added to the surface's colour in the band (alpha kept)",
    )


class Look(Model):
    kind: Literal["cel"] = "cel"
    color: Literal["material", "ramp"] | RGBA8 = Field(
        default="material",
        description="material: the model's own glTF colours and base-colour texture; an RGBA: "
        "one flat colour; ramp: the bands' colours are the colours",
    )
    bands: Ramp | None = Field(
        default=None,
        description="the light ramp, s = lit value / 255; default: shadow below 0.5, white "
        "from 0.5 (with color ramp: four colours from dark to light)",
    )
    shadow: RGBA8 = Field(
        default_factory=lambda: list(DEFAULT_SHADOW),
        description="the shadow band's colour when bands are not given (it multiplies)",
    )
    ambient: Byte = Field(default=0, description="the lit value where no light reaches, 0-255")
    light: Vec3 | LookLight | None = Field(
        default=None,
        description="one white directional light along this direction (as a directional "
        "light's `direction`), camera-relative: in the view's space (x right, y up, z towards "
        "the viewer), so that every direction of a sheet is lit alike; "
        '{"direction": [x, y, z], "space": "world"} fixes it in the world. Default: the '
        "scene's lights where it gives them, else along [0.6, -0.7, -0.9] in the view, from the "
        "upper left in front",
    )
    filter: Literal["nearest", "linear"] = Field(
        default="nearest", description="the bands' filter: nearest for hard bands"
    )
    highlight: LookHighlight | None = Field(
        default=None,
        description="a specular band, built from the seed's pipeline: COLOR1's green carries "
        "the specular attenuation of a second, specular light along the look's light (the "
        "band's light keeps red), a texgen reads both, and a stage adds the highlight "
        "texture's colour where the lobe passes 1 - size; needs the look's own light",
    )
    rim: LookRim | None = Field(
        default=None,
        description="a rim band, built from the seed's pipeline: a normal texgen (s = the "
        "eye-space normal's z) reads a texture whose texels below `width` hold the rim's "
        "colour, and a stage adds it",
    )
    rate: Literal["pixel", "vertex"] = Field(
        default="pixel",
        description="where the light is computed: pixel (a band edge follows the surface, not "
        "its triangles; the scene's lighting_rate) or vertex, the console's (blocky band edges "
        "on a low-poly model)",
    )
    shadows: bool | ShadowOptions = Field(
        default=False,
        description="the look's light casts shadows (true, or {size, pcf, bias}): the parts "
        "it does not reach fall in the shadow band; per pixel, so rate vertex is refused; "
        "needs the look's own light (with lights given, set lights[].shadows)",
    )


def _bands(look: Look) -> dict[str, Any]:
    if look.bands is not None:
        # soft edges become the plain stops they stand for, so the expansion shows them
        plain = without_soft_edges(look.bands).model_dump(mode="json")
        for stop in plain["stops"]:
            if not stop.get("soft"):
                del stop["soft"]  # a hard edge: the stop as it always read
        return plain
    if look.color == "ramp":
        stops = [
            {"at": k / len(DEMO_COLOURS), "color": list(c)} for k, c in enumerate(DEMO_COLOURS)
        ]
    else:
        stops = [{"at": 0.0, "color": list(look.shadow)}, {"at": BAND_EDGE, "color": [255] * 4}]
    return {"stops": stops, "interpolation": "constant", "size": 256}


def expand(look: Look, file_lights: bool = False) -> dict[str, Any]:
    """The scene fields a look stands for. With `file_lights` (gltf_lights) the lit channel
    attenuates by distance and cone, as the file's point and spot lights ask."""
    a = look.ambient
    lit = {"lighting": True, "diffuse": "clamp", "attenuation": "spot" if file_lights else "none"}
    unlit_material = {"lighting": False, "material_source": "gltf"}
    band_texture = {"ramp": _bands(look), "filter": look.filter, "texel_rule": "seed"}
    out: dict[str, Any] = {
        "registers": {
            "material0": [255, 255, 255, 255],
            "ambient0": [0, 0, 0, 255],
            "material1": [255, 255, 255, 255],
            "ambient1": [a, a, a, 255],
        },
        "texgens": [{"source": "color1"}],
        "textures": [band_texture],
    }
    times_band = {"a": "zero", "b": "prev", "c": "texture", "d": "zero"}
    keep_alpha = {"a": "zero", "b": "zero", "c": "zero", "d": "prev"}
    if look.color == "material":
        out["channels"] = {
            "color0": unlit_material,
            "alpha0": unlit_material,
            "color1": lit,
            "alpha1": {"lighting": False},
        }
        out["texgens"].append({"source": "uv0"})
        # sampled as viewers sample glTF textures (GL's convention; the seed rule is for ramps)
        out["textures"].append(
            {"material": "baseColor", "filter": "linear", "wrap": "repeat", "texel_rule": "gl"}
        )
        out["stages"] = [
            # base colour x its texture (glTF's base colour), then x the band
            {"texgen": 1, "texture": 1, "raster": "pair0", "preset": "modulate"},
            {"texgen": 0, "texture": 0, "raster": "none", "color": times_band, "alpha": keep_alpha},
        ]
    elif look.color == "ramp":
        out["channels"] = {
            "color0": {"lighting": False},
            "alpha0": unlit_material,
            "color1": lit,
            "alpha1": {"lighting": False},
        }
        out["stages"] = [
            {
                "texgen": 0,
                "texture": 0,
                "raster": "pair0",
                "color": {"a": "zero", "b": "zero", "c": "zero", "d": "texture"},
                "alpha": {"a": "zero", "b": "zero", "c": "zero", "d": "raster"},
            }
        ]
    else:
        out["registers"]["material0"] = list(look.color)
        out["channels"] = {
            "color0": {"lighting": False},
            "alpha0": {"lighting": False},
            "color1": lit,
            "alpha1": {"lighting": False},
        }
        out["stages"] = [{"texgen": 0, "texture": 0, "raster": "pair0", "preset": "modulate"}]
    if look.light is not None:
        light = look.light if isinstance(look.light, LookLight) else LookLight(direction=look.light)
        out["lights"] = [
            {"kind": "directional", "space": light.space, "direction": list(light.direction)}
        ]
        if look.highlight is not None:
            _highlight(out, look.highlight, light)
        if look.shadows is not False:
            # the band's light and the highlight's: no highlight where the light is shadowed
            given = look.shadows
            shadows = given.model_dump() if isinstance(given, ShadowOptions) else True
            for entry in out["lights"]:
                entry["shadows"] = shadows
    if look.rim is not None:
        _rim(out, look.rim)
    return out


def _rim(out: dict[str, Any], rim: LookRim) -> None:
    """The rim's registers (LookRim): a normal texgen with s = n.z, a texture row whose texels
    wholly below `width` (the seed's nearest rule: texel i holds s in [(i - 0.5) / W,
    (i + 0.5) / W)) hold the colour, and a stage that adds it."""
    out["texgens"].append({"source": "normal", "matrix": [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]})
    off, on = [0, 0, 0, 0], list(rim.color)
    row = [on if (i + 0.5) / RIM_TEXELS <= rim.width else off for i in range(RIM_TEXELS)]
    out["textures"].append(
        {"rows": [row], "filter": "nearest", "wrap": "clamp", "texel_rule": "seed"}
    )
    out["stages"].append(
        {
            "texgen": len(out["texgens"]) - 1,
            "texture": len(out["textures"]) - 1,
            "raster": "none",
            "color": {"a": "texture", "b": "zero", "c": "zero", "d": "prev"},  # prev + rim
            "alpha": {"a": "zero", "b": "zero", "c": "zero", "d": "prev"},
        }
    )


def _highlight(out: dict[str, Any], h: LookHighlight, light: LookLight) -> None:
    """The highlight's registers (LookHighlight): the band's light lights red alone, a
    specular light along it green alone, in COLOR1 with specular attenuation (which leaves a
    directional light's term as it is: its coefficients give 1), ambient green 0; the texgen's
    t is then the lobe, and a stage adds the highlight texture's row for it."""
    out["lights"][0]["color"] = [255, 0, 255, 255]
    out["lights"].append(
        {
            "kind": "specular",
            "space": light.space,
            "direction": list(light.direction),
            "color": [0, 255, 0, 255],
            "shininess": HIGHLIGHT_SHININESS,
        }
    )
    out["channels"]["color1"] = {**out["channels"]["color1"], "attenuation": "specular"}
    ambient = out["registers"]["ambient1"]
    out["registers"]["ambient1"] = [ambient[0], 0, ambient[2], 255]
    # row j holds t in [(j - 0.5) / H, (j + 0.5) / H) (the seed's nearest rule): the band
    # rows are those wholly at or past 1 - size
    first = math.ceil((1.0 - h.size) * HIGHLIGHT_ROWS + 0.5)
    off, on = [0, 0, 0, 0], list(h.color)
    rows = [[on if j >= first else off] for j in range(HIGHLIGHT_ROWS)]
    out["textures"].append(
        {"rows": rows, "filter": "nearest", "wrap": "clamp", "texel_rule": "seed"}
    )
    keep_alpha = {"a": "zero", "b": "zero", "c": "zero", "d": "prev"}
    out["stages"].append(
        {
            "texgen": 0,
            "texture": len(out["textures"]) - 1,
            "raster": "none",
            "color": {"a": "texture", "b": "zero", "c": "zero", "d": "prev"},  # prev + highlight
            "alpha": keep_alpha,
        }
    )


def _light_default(data: dict[str, Any], look: Look) -> Look:
    """The look's light where neither it nor the scene gives one."""
    if look.light is None and "lights" not in data and not data.get("gltf_lights"):
        return look.model_copy(update={"light": LookLight()})
    return look


Expanded = tuple[dict[str, Any], list[tuple[tuple[str | int, ...], str]]]


def expand_document(data: dict[str, Any], look: Look) -> Expanded:
    """The document with the look's fields filled in, and the conflicts: a field the look
    writes that the document gives too (each named at both places)."""
    fields = expand(_light_default(data, look), bool(data.get("gltf_lights")))
    conflicts: list[tuple[tuple[str | int, ...], str]] = []
    if look.highlight is not None and "lights" not in fields:
        conflicts.append(
            (
                ("look", "highlight"),
                "the highlight follows the look's own light: give look.light instead of "
                "lights (or gltf_lights)",
            )
        )
    if look.shadows is not False and "lights" not in fields:
        conflicts.append(
            (
                ("look", "shadows"),
                "the look's shadows are its own light's: give look.light, or set "
                "lights[].shadows on the scene's lights",
            )
        )
    if look.shadows is not False and look.rate == "vertex":
        conflicts.append(
            (("look", "shadows"), "shadows are computed per pixel: leave look.rate pixel")
        )
    raw = data.get("look")
    given: dict[str, Any] = raw if isinstance(raw, dict) else {}
    if "lighting_rate" not in data:
        fields["lighting_rate"] = look.rate
    elif "rate" in given:
        conflicts.append((("look", "rate"), "give look.rate or lighting_rate, not both"))
        conflicts.append((("lighting_rate",), "give look.rate or lighting_rate, not both"))
    for name in fields:
        if name in data and name != "lighting_rate":
            conflicts.append(
                (("look",), f"the look sets {name}, which the scene gives too: leave one out")
            )
            conflicts.append(((name,), "the look sets this field too: leave one out"))
    return {**data, **fields}, conflicts


__all__ = [
    "LOOK_FIELDS",
    "Look",
    "LookHighlight",
    "LookLight",
    "LookRim",
    "expand",
    "expand_document",
]
