"""What the document asks of glTF materials, resolved and checked before the mesh is read:
each channel's inputs (material_source "gltf" reads the pair's vertex colour, which the
renderer fills with the material colours, renderer/materials.py), and which coordinate set
serves which material slot. Conflicting demands are refused by name here."""

from __future__ import annotations

from renderer.errors import SceneError
from renderer.scene import Channel
from schemas import scene as doc
from schemas.base import CHANNEL_NAMES
from schemas.scene import stage_uses_texture


def channels_of(document: doc.Scene) -> tuple[list[Channel], frozenset[int]]:
    """The four channels, and the pairs whose material colour is the glTF material's. A pair
    that also reads its vertex colour (COLOR_0 / COLOR_1) in another field cannot have both:
    that is refused by name. With gltf_lights, a channel without a mask takes every light of
    the file once it is read (renderer.assemble): its mask is left empty here."""
    n_lights = 0 if document.gltf_lights else len(document.lights)
    channels: list[Channel] = []
    gltf_pairs: set[int] = set()
    for c, name in enumerate(CHANNEL_NAMES):
        ch: doc.Channel = getattr(document.channels, name)
        mask = tuple(sorted(ch.lights)) if ch.lights is not None else tuple(range(n_lights))
        source = ch.material_source
        if source == "gltf":
            gltf_pairs.add(c // 2)
            source = "vertex"
        channels.append(
            Channel(ch.lighting, source, ch.ambient_source, mask, ch.diffuse, ch.attenuation)
        )
    for c, name in enumerate(CHANNEL_NAMES):
        ch = getattr(document.channels, name)
        if c // 2 not in gltf_pairs:
            continue
        for field in ("material_source", "ambient_source"):
            if getattr(ch, field) == "vertex" and (field == "material_source" or ch.lighting):
                raise SceneError(
                    ("channels", name, field),
                    f"reads pair {c // 2}'s vertex colour, which material_source gltf replaces "
                    "with the glTF material colour in this pair",
                )
    return channels, frozenset(gltf_pairs)


def uv_slots(document: doc.Scene, stages: list[doc.Stage]) -> dict[str, str]:
    """uv0 / uv1 -> the material slot whose coordinates it reads instead (a texgen reading it
    for a material texture). uv0 or uv1 can serve one slot, or plain coordinates, in one scene:
    two demands on one set are refused by name."""
    slots = {t: tex.material for t, tex in enumerate(document.textures) if tex.material}
    if not slots:
        return {}
    demands: dict[str, dict[str | None, int]] = {}
    for s in stages:
        if not stage_uses_texture(s):
            continue
        source = document.texgens[s.texgen].source
        if source in ("uv0", "uv1"):
            demands.setdefault(source, {}).setdefault(slots.get(s.texture), s.texgen)
    out: dict[str, str] = {}
    for src, wanted in demands.items():
        if len(wanted) > 1:
            tg = max(wanted.values())
            names = ", ".join(f"{k or 'plain'} coordinates" for k in wanted)
            raise SceneError(
                ("texgens", tg, "source"),
                f"{src} would serve {names}; give each material slot a texgen of its own set",
            )
        (slot,) = wanted
        if slot is not None:
            out[src] = slot
    return out
