"""sheet.json: the JSON array that Aseprite writes with the `{frame}` item filename, which engines
and sprite tools import (Phaser's load.aseprite and anims.createFromAseprite, Godot and Unity
importers, LibGDX): frames are named "0", "1", ... as Phaser looks them up."""

from __future__ import annotations

from typing import Any

from service.frames.formats import Sheet


def write(sheet: Sheet) -> dict[str, Any]:
    """`frames[]` with filename, frame, rotated, trimmed, spriteSourceSize, sourceSize, pivot
    and duration, and `meta` with the image, its size, format, scale and the frame tags."""
    src_w, src_h = sheet.source
    frames = [
        {
            "filename": str(i),
            "frame": {"x": c.x, "y": c.y, "w": c.w, "h": c.h},
            "rotated": False,
            "trimmed": (c.w, c.h) != (src_w, src_h),
            "spriteSourceSize": {"x": sheet.trim[0], "y": sheet.trim[1], "w": c.w, "h": c.h},
            "sourceSize": {"w": src_w, "h": src_h},
            "pivot": {"x": c.pivot[0], "y": c.pivot[1]},
            "duration": c.duration_ms,
        }
        for i, c in enumerate(sheet.cells)
    ]
    tags = [
        {"name": t.name, "from": t.first, "to": t.last, "direction": "forward"} for t in sheet.tags
    ]
    return {
        "frames": frames,
        "meta": {
            "app": "toonlit",
            "version": "1",
            "image": sheet.image,
            "format": "RGBA8888",
            "size": {"w": sheet.size[0], "h": sheet.size[1]},
            "scale": "1",
            "frameTags": tags,
        },
    }
