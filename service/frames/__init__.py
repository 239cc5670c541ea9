"""Multi-frame answers: directions x animation times drawn as frames, laid out in a sheet,
described in frames.json and sheet.json, played as an animated PNG."""

from service.frames.meta import (
    bounds_of,
    direction_runs,
    durations_ms,
    frames_meta,
    sheet_json,
)
from service.frames.sheet import animation_png, sheet_columns, sheet_png, sprite_sheet

__all__ = [
    "animation_png",
    "bounds_of",
    "direction_runs",
    "durations_ms",
    "frames_meta",
    "sheet_columns",
    "sheet_json",
    "sheet_png",
    "sprite_sheet",
]
