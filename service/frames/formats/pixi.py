"""sheet.pixi.json: TexturePacker's JSON hash as PixiJS 8's Assets.load reads a spritesheet:
frames keyed `<tag>/<n>`, each with its `anchor` (the pivot, as fractions of its source size,
which Pixi makes the texture's default anchor), and `animations` naming each tag's keys in
order, so that `new AnimatedSprite(sheet.animations["Walk_S"])` plays it."""

from __future__ import annotations

from typing import Any

from service.frames.formats import Sheet, frame_fields, meta


def write(sheet: Sheet, packs: list[str] | None = None) -> dict[str, Any]:
    """One page's hash; the first page of several names the others in
    `meta.related_multi_packs`, which Pixi loads beside it (each page's `animations` are its
    own tags: a sheet's `linkedSheets` hold the rest)."""
    frames: dict[str, Any] = {}
    animations: dict[str, list[str]] = {}
    for tag in sheet.tags:
        keys = [f"{tag.name}/{tag.start + n}" for n in range(tag.last - tag.first + 1)]
        for key, c in zip(keys, sheet.cells[tag.first : tag.last + 1], strict=True):
            frames[key] = {
                **frame_fields(sheet, c),
                "anchor": {"x": c.pivot[0], "y": c.pivot[1]},
                "duration": c.duration_ms,
            }
        animations[tag.name] = keys
    info = meta(sheet)
    if packs:
        info["related_multi_packs"] = packs
    return {"frames": frames, "animations": animations, "meta": info}
