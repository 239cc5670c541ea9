"""Exporters: a scene's look as an engine's material, one module an engine (threejs.py,
godot.py). Each is built on the shader generator's canonical key (renderer.shadergen), so the
exported code enables exactly the channels, lights, texgens and stages the scene uses, in the
arithmetic of the scene's tier (hardware: 8-bit colours, the light sum in 1/255 units, the
clamp, one ramp lookup by the scene's texel rule).

What an engine cannot be given as toonlit draws it is said in the export's warnings (and its
README.txt), never silently left out."""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from renderer import shadergen
from renderer.errors import SceneError
from renderer.png import encode
from renderer.scene import Scene, batch_scene
from renderer.shadergen import ShaderKey

TARGETS = ("threejs", "godot4", "godot3")


@dataclass
class Export:
    """An export's files (zip members, by path) and what it could not carry."""

    files: dict[str, bytes] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class LightSpec:
    """A light as the engine moves it: its kind, its space (world or the camera's view) and
    position / direction there, its colour and attenuation registers (semantics.md 4-5)."""

    kind: str
    space: str
    position: tuple[float, float, float] | None
    direction: tuple[float, float, float] | None
    color: tuple[int, int, int, int]
    a: tuple[float, float, float]
    k: tuple[float, float, float]


@dataclass
class Prepared:
    """What every exporter starts from: the scene as toonlit draws it, its key and sources,
    its lights as given, and the warnings so far."""

    scene: Scene
    key: ShaderKey
    sources: shadergen.Sources
    lights: list[LightSpec]
    document: dict[str, Any]
    warnings: list[str]


def not_carried(scene: Scene, key: ShaderKey, materials: bool) -> list[str]:
    """What toonlit draws for the scene that an exported material does not. `materials`: the
    target takes each glTF material's base colour and texture from the engine's own."""
    out = []
    gltf_textures = any(t.min_filter is not None for b in scene.batches for t in b.textures)
    if gltf_textures and not materials:
        out.append(
            "the glTF materials' base-colour textures are not carried: give the material a "
            "flat colour or a ramp look (look.color), or bind your own texture to the sampler"
        )
    if scene.linear_pairs and not materials:
        out.append(
            "the glTF materials' base colours (material_source gltf) are not carried: the "
            "exported material reads the mesh's vertex colour attribute (white without one)"
        )
    if key.alpha_test:
        out.append("alphaMode MASK is not carried: set the engine material's alpha test")
    if scene.outline is not None and not (materials and scene.outline.method == "hull"):
        what = "an inverted hull (createOutline)" if materials else "the engine's outline effect"
        out.append(
            f"the {scene.outline.method} outline is toonlit's own pass, not carried as it is: "
            f"draw {what}"
        )
    if any(light.shadows is not None for light in scene.lights):
        out.append("cast shadows are not carried: use the engine's shadow maps")
    if scene.finish is not None:
        out.append("pixel art and the silhouette ring are image finishes, not carried")
    return out


def prepare(
    scene: Scene, lights: list[LightSpec], raw: dict[str, Any], materials: bool = False
) -> Prepared:
    """A renderer scene's key (the final image alone) and GLSL, with its lights as given.
    `materials`: the target binds each glTF material's own base colour and texture, so the
    key is the first material's (a material texture sampled as glTF says, decoded from sRGB),
    which every material of the model shares but for the values the engine binds."""
    warnings = []
    if scene.accuracy == "reference":
        # the reference tier lights on the CPU: an engine gets the hardware tier's arithmetic
        scene = replace(scene, accuracy="hardware")
        warnings.append(
            "reference accuracy is the CPU's float64 evaluation: the material uses the "
            "hardware tier's arithmetic, which agrees with it but for rare 8-bit steps"
        )
    view = batch_scene(scene, scene.batches[0]) if materials and scene.batches else scene
    key = shadergen.make_key(view, ("final",))
    warnings += not_carried(scene, key, materials)
    return Prepared(view, key, shadergen.generate(key), lights, raw, warnings)


def texture_pngs(scene: Scene, key: ShaderKey) -> dict[int, bytes]:
    """Every texture the key samples, as an RGBA8 PNG (row t = 0 first, as the engines'
    data textures take it unflipped)."""
    return {
        t.index: encode(np.ascontiguousarray(scene.textures[t.index].texels)) for t in key.textures
    }


def readme(prepared: Prepared, target: str, carried: list[str], usage: str) -> bytes:
    """README.txt: how to use the files, what is and is not carried, the scene it came from."""
    key = prepared.key
    lines = [
        f"toonlit export for {target}",
        "",
        usage.strip(),
        "",
        "Carried:",
        f"* accuracy: {key.accuracy} (8-bit colours, the light sum in units of 1/255, "
        "clamped, then one ramp lookup)"
        if key.accuracy != "fast"
        else "* accuracy: fast",
        f"* lighting rate: {key.lighting_rate} (per {'fragment' if key.lighting_rate == 'pixel' else 'vertex'})",
        f"* lights: {list(key.lights)} of {len(prepared.scene.lights)}; each one's uniforms "
        "move it at run time",
        "* texel rules: "
        + (
            ", ".join(
                f"texture {t.index} {t.filter}/{t.texel_rule or 'sampler'}" for t in key.textures
            )
            or "none"
        ),
        f"* stages: {len(key.stages)}",
        *[f"* {c}" for c in carried],
        "",
        "Not carried:" if prepared.warnings else "Not carried: nothing the scene uses.",
        *[f"* {w}" for w in prepared.warnings],
        "",
        "The scene it came from:",
        json.dumps(prepared.document, indent=1),
        "",
    ]
    return "\n".join(lines).encode()


def export(scene: Scene, target: str, lights: list[LightSpec], raw: dict[str, Any]) -> Export:
    """The engine's files for the scene (`raw`: the document as given, for the README)."""
    if target not in TARGETS:
        raise SceneError(("target",), f"no exporter {target!r}: one of {', '.join(TARGETS)}")
    prepared = prepare(scene, lights, raw, materials=target == "threejs")
    if target == "threejs":
        from renderer.export import threejs

        return threejs.export(prepared)
    from renderer.export import godot

    return godot.export(prepared, 4 if target == "godot4" else 3)


__all__ = ["TARGETS", "Export", "LightSpec", "Prepared", "export", "prepare"]
