"""sheet.json: the JSON array that Aseprite writes with the `{frame}` item filename, which engines
and sprite tools import (Phaser's load.aseprite and anims.createFromAseprite, Godot and Unity
importers, LibGDX): frames are named "0", "1", ... as Phaser looks them up."""

from __future__ import annotations

from typing import Any

from service.frames.formats import Sheet, frame_fields, meta


def write(sheet: Sheet) -> dict[str, Any]:
    """`frames[]` with filename, frame, rotated, trimmed, spriteSourceSize, sourceSize, pivot
    and duration, and `meta` with the image, its size, format, scale and the frame tags."""
    frames = [
        {
            "filename": str(i),
            **frame_fields(sheet, c),
            "pivot": {"x": c.pivot[0], "y": c.pivot[1]},
            "duration": c.duration_ms,
        }
        for i, c in enumerate(sheet.cells)
    ]
    tags = [
        {"name": t.name, "from": t.first, "to": t.last, "direction": "forward"} for t in sheet.tags
    ]
    return {"frames": frames, "meta": {**meta(sheet), "frameTags": tags}}
