"""sheet.pixi.json: TexturePacker's JSON hash as PixiJS 8's Assets.load reads a spritesheet:
frames keyed `<tag>/<n>`, each with its `anchor` (the pivot, as fractions of its source size,
which Pixi makes the texture's default anchor), and `animations` naming each tag's keys in
order, so that `new AnimatedSprite(sheet.animations["Walk_S"])` plays it."""

from __future__ import annotations

from typing import Any

from service.frames.formats import Sheet


def write(sheet: Sheet) -> dict[str, Any]:
    src_w, src_h = sheet.source
    frames: dict[str, Any] = {}
    animations: dict[str, list[str]] = {}
    for tag in sheet.tags:
        keys = []
        for n, i in enumerate(range(tag.first, tag.last + 1)):
            c = sheet.cells[i]
            key = f"{tag.name}/{n}"
            frames[key] = {
                "frame": {"x": c.x, "y": c.y, "w": c.w, "h": c.h},
                "rotated": False,
                "trimmed": (c.w, c.h) != (src_w, src_h),
                "spriteSourceSize": {"x": sheet.trim[0], "y": sheet.trim[1], "w": c.w, "h": c.h},
                "sourceSize": {"w": src_w, "h": src_h},
                "anchor": {"x": c.pivot[0], "y": c.pivot[1]},
                "duration": c.duration_ms,
            }
            keys.append(key)
        animations[tag.name] = keys
    return {
        "frames": frames,
        "animations": animations,
        "meta": {
            "app": "toonlit",
            "version": "1",
            "image": sheet.image,
            "format": "RGBA8888",
            "size": {"w": sheet.size[0], "h": sheet.size[1]},
            "scale": "1",
        },
    }
