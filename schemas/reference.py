"""The scene reference (docs/reference.md), generated from the pydantic models, so that it
cannot drift from the code: `python -m schemas.reference` writes it and a test compares.

Every object of the document gets a table: each field with its type and bounds (from the JSON
Schema the models publish), its default (the model's own, factories called) and its
description."""

from __future__ import annotations

import json
import sys
import typing
from pathlib import Path
from typing import Any

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from schemas.scene import Scene

OUT = Path(__file__).resolve().parent.parent / "docs" / "reference.md"

HEAD = """# Scene reference

Generated from the scene document's pydantic models by `python -m schemas.reference` (a test
fails when this page and the code disagree). The normative meaning of every field is in
`spec/semantics.md` and `spec/api.md`; the guides show them at work. Colours are RGBA8 lists,
vectors lists of numbers; a field left out takes its default.
"""

# what a field is, where its model does not say (the models' own descriptions win; a test
# checks that every field has one or the other)
NOTES = {
    "Mesh.arrays": "raw arrays: positions, normals, colours, uvs, indices",
    "Mesh.builtin": "a builtin shape",
    "Mesh.detail": "a builtin's tessellation level",
    "MeshArrays.positions": "vertex positions (model space)",
    "MeshArrays.normals": "vertex normals; computed when absent",
    "MeshArrays.colors": "vertex colours (COLOR_0), RGBA8",
    "MeshArrays.uvs": "texture coordinates (TEXCOORD_0)",
    "MeshArrays.indices": "triangle list; absent: consecutive triples",
    "Camera.eye": "a placed camera's position",
    "Camera.target": "the point it looks at",
    "Camera.up": "its up direction",
    "Camera.projection": "perspective or orthographic",
    "Camera.fov_y": "vertical field of view, degrees (perspective)",
    "Camera.ortho_height": "the view's height in world units (orthographic)",
    "Camera.near": "near clipping distance",
    "Camera.far": "far clipping distance",
    "Image.width": "pixels",
    "Image.height": "pixels",
    "Image.background": "RGBA8 where no triangle covers a pixel; alpha 0 for sprites",
    "Light.kind": "point, spot, directional or specular (semantics.md section 5)",
    "Light.space": "world (moved by the view) or view (eye space as given)",
    "Light.color": "RGBA8; each component lights its channel",
    "Light.position": "point and spot lights",
    "Light.direction": "the direction the light travels (spot, directional, specular)",
    "Light.spot": "the spot cone preset (spot lights)",
    "Light.distance": "the distance falloff preset (point and spot lights)",
    "Light.shininess": "the specular exponent preset (specular lights)",
    "Light.a": "angle attenuation coefficients, overriding the preset",
    "Light.k": "distance attenuation coefficients, overriding the preset",
    "Spot.cutoff": "the cone's half angle, degrees",
    "Spot.fn": "the spot preset (semantics.md section 5)",
    "Distance.ref_distance": "where the attenuation is exactly ref_brightness",
    "Distance.ref_brightness": "the attenuation at ref_distance, 0 < b < 1",
    "Distance.fn": "the distance preset",
    "Channels.color0": "pair 0's colour channel",
    "Channels.alpha0": "pair 0's alpha channel",
    "Channels.color1": "pair 1's colour channel",
    "Channels.alpha1": "pair 1's alpha channel",
    "Channel.lighting": "lit by its lights, or the material colour alone",
    "Channel.ambient_source": "the ambient colour: the register or the vertex colour",
    "Channel.diffuse": "the diffuse function: clamp, signed or none",
    "Channel.attenuation": "spot (angle and distance), specular, or none",
    "Registers.material0": "pair 0's material colour",
    "Registers.ambient0": "pair 0's ambient colour",
    "Registers.material1": "pair 1's material colour",
    "Registers.ambient1": "pair 1's ambient colour",
    "Texgen.source": "color0 / color1: s = R/255, t = G/255 of that lit colour; uv0 / uv1",
    "Texture.rows": "texels: row j is t index j, each a list of RGBA8",
    "Texture.filter": "nearest or linear (semantics.md section 7)",
    "Texture.wrap": "clamp, repeat or mirror",
    "Texture.texel_rule": "seed (the console's rounding, the default) or gl",
    "Ramp.stops": "at least one stop, in any order",
    "Ramp.interpolation": "constant bands, or blended between stops",
    "Ramp.size": "texels in the row",
    "Stop.at": "where the stop is on s, 0 to 1",
    "Stop.color": "its RGBA8 colour",
    "Stage.texgen": "the texgen whose coordinates it samples with",
    "Stage.texture": "the texture it samples",
    "Stage.raster": "the channel pair it reads as `raster`",
    "Stage.preset": "modulate, replace, passclr, decal or blend",
    "Stage.color": "the colour op, overriding the preset's inputs",
    "Stage.alpha": "the alpha op, overriding the preset's inputs",
    "Stage.konst": "the stage's constant colour (`konst`)",
    "StageOp.a": "input a of d + (1 - c) a + c b",
    "StageOp.b": "input b",
    "StageOp.c": "input c",
    "StageOp.d": "input d",
    "StageOp.bias": "0, +0.5 or -0.5",
    "StageOp.scale": "0.5, 1, 2 or 4",
    "Outputs.images": "final and the per-channel debug images",
    "Outputs.vertices": "the per-vertex dump (default false with several frames)",
    "Outputs.vertex_detail": "every light's terms in the dump",
    "Animation.index": "which of the model's animations",
    "Outline.color": "RGBA8",
    "Look.kind": "cel: banded light over the model's colours",
    "Turntable.frames": "directions around the model",
    "Turntable.elevation": "degrees above the horizon",
}


def note(model: type[BaseModel], key: str) -> str:
    """The note on `key` of `model` or of the model it extends."""
    for m in model.__mro__:
        if f"{m.__name__}.{key}" in NOTES:
            return NOTES[f"{m.__name__}.{key}"]
    return ""


def _models(root: type[BaseModel]) -> list[type[BaseModel]]:
    """Every model reachable from `root`, in first-met order."""
    seen: list[type[BaseModel]] = []

    def visit(annotation: Any) -> None:
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            if annotation in seen:
                return
            seen.append(annotation)
            for f in annotation.model_fields.values():
                visit(f.annotation)
            return
        for arg in typing.get_args(annotation):
            visit(arg)

    visit(root)
    return seen


def _anchor(name: str) -> str:
    return name.lower()


def _bounds(node: dict[str, Any]) -> str:
    lo = node.get("minimum", node.get("exclusiveMinimum"))
    hi = node.get("maximum", node.get("exclusiveMaximum"))
    lo_s = "" if lo is None else (">" if "exclusiveMinimum" in node else ">=") + f" {lo:g}"
    hi_s = "" if hi is None else ("<" if "exclusiveMaximum" in node else "<=") + f" {hi:g}"
    return ", ".join(x for x in (lo_s, hi_s) if x)


def type_of(node: dict[str, Any]) -> str:
    """A JSON Schema node as a short phrase."""
    if "$ref" in node:
        name = node["$ref"].rsplit("/", 1)[-1]
        return f"[{name}](#{_anchor(name)})"
    for key in ("anyOf", "oneOf"):
        if key in node:
            options = [type_of(n) for n in node[key] if n.get("type") != "null"]
            return " or ".join(dict.fromkeys(options))
    if "enum" in node:
        return " | ".join(f"`{json.dumps(v)}`" for v in node["enum"])
    if "const" in node:
        return f"`{json.dumps(node['const'])}`"
    t = node.get("type")
    if t == "array":
        n_lo, n_hi = node.get("minItems"), node.get("maxItems")
        items = type_of(node.get("items", {}))
        if n_lo is not None and n_lo == n_hi:
            count = f"{n_lo} x "
        elif n_lo or n_hi is not None:
            count = f"{n_lo or 0} to {n_hi if n_hi is not None else 'any'} x "
        else:
            count = "list of "
        return f"{count}{items}"
    if t == "object":
        extra = node.get("additionalProperties")
        return f"map of {type_of(extra)}" if isinstance(extra, dict) else "object"
    if t in ("integer", "number"):
        b = _bounds(node)
        return f"{t} ({b})" if b else str(t)
    return str(t or "any")


def _default(model: type[BaseModel], name: str) -> str:
    f = model.model_fields[name]
    if f.is_required():
        return "required"
    factory = f.default_factory
    value = factory() if factory is not None else f.default  # type: ignore[call-arg]
    if value is PydanticUndefined or value is None:
        return ""
    if isinstance(value, BaseModel):
        return "(its defaults)"
    if isinstance(value, list) and value and isinstance(value[0], BaseModel):
        value = [v.model_dump(mode="json", exclude_none=True) for v in value]
    text = json.dumps(value)
    return f"`{text}`" if len(text) <= 60 else "(see the model)"


def _cell(text: str) -> str:
    return " ".join(text.replace("|", "\\|").split())


def reference() -> str:
    schema = Scene.model_json_schema()
    defs = schema.get("$defs", {})
    parts = [HEAD]
    for model in _models(Scene):
        name = model.__name__
        node = schema if model is Scene else defs.get(name, {})
        props = node.get("properties", {})
        parts.append(f"\n## {name}\n")
        doc = (model.__doc__ or "").strip()
        if doc and model is not BaseModel:
            parts.append(" ".join(doc.split()) + "\n")
        parts.append("| field | type | default | what |\n|---|---|---|---|")
        for field_name, f in model.model_fields.items():
            key = f.alias or field_name
            prop = props.get(key, {})
            what = f.description or prop.get("description", "") or note(model, key)
            parts.append(
                f"| `{key}` | {_cell(type_of(prop))} | {_cell(_default(model, field_name))} "
                f"| {_cell(what)} |"
            )
    return "\n".join(parts) + "\n"


def main() -> None:
    OUT.write_text(reference())
    print(f"wrote {OUT}", file=sys.stderr)


if __name__ == "__main__":
    main()
