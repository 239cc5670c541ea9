"""The sheet's engine formats, one module a format, each a pure function of one description of
the sheet (`describe`): its cells, their durations and directions, the pivot and the tags. Adding
an engine adds one module here and one line to `files`.

Tags name what a game needs: `<clip>_<direction>` (`Walk_S`), the direction named by where the
character faces on screen, from the camera that drew it: `S` faces the viewer (the camera on
the model's front, glTF's +Z), `W` screen-left (the camera at +X), `N` away, `E` right; 4, 8 or
16 names as the request has directions."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from renderer.scene import Scene as RenderScene
from service.frames.meta import _rows, direction_runs, durations_ms


@dataclass(frozen=True)
class Cell:
    x: int  # the cell's rectangle in the sheet image
    y: int
    w: int
    h: int
    duration_ms: int
    direction: int
    pivot: tuple[float, float]  # fractions of the source, from its top left


# the facing directions clockwise on screen from S, a 16th of a turn apart (the camera's azimuth
# about +y, from +z towards +x, is 0 for S and 90 for W: renderer.framing.toward_eye)
COMPASS = ("S", "SSW", "SW", "WSW", "W", "WNW", "NW", "NNW",
           "N", "NNE", "NE", "ENE", "E", "ESE", "SE", "SSE")  # fmt: skip


def azimuth(view: np.ndarray) -> float:
    """The camera's azimuth in degrees, [0, 360), from its view matrix: its +z axis (the third
    row of the rotation) points from the target to the eye."""
    back = view[2, :3]
    return math.degrees(math.atan2(float(back[0]), float(back[2]))) % 360.0


def direction_names(azimuths: list[float]) -> list[str]:
    """A compass name a direction: of 4 names for up to 4 directions, 8 for up to 8, else 16;
    two directions that round to one name keep it with their index after it."""
    n = len(azimuths)
    every = 4 if n <= 4 else 2 if n <= 8 else 1
    names = COMPASS[::every]
    step = 360.0 / len(names)
    picked = [names[round(a / step) % len(names)] for a in azimuths]
    return [p if picked.count(p) == 1 else f"{p}{k}" for k, p in enumerate(picked)]


@dataclass(frozen=True)
class Tag:
    name: str
    first: int  # cell indices, both included
    last: int


@dataclass(frozen=True)
class Sheet:
    image: str
    size: tuple[int, int]  # the sheet image's width and height
    source: tuple[int, int]  # a cell's size before any trim
    trim: tuple[int, int]  # where the trimmed cell lies in its source
    pivot: tuple[float, float]  # the first cell's (every cell's, but for views' own ground)
    cells: tuple[Cell, ...]
    tags: tuple[Tag, ...]

    @property
    def trimmed(self) -> bool:
        return bool(self.cells) and (self.cells[0].w, self.cells[0].h) != self.source


def describe(
    scenes: list[RenderScene], grid: dict[str, int], image: str = "sprite_sheet.png"
) -> Sheet:
    """The sheet that `grid` (service.frames.sheet.sprite_sheet's) lays the scenes' frames in."""
    w, h, columns = grid["cell_width"], grid["cell_height"], grid["columns"]
    pad = grid.get("padding", 0)
    layout = scenes[0].sheet
    pivot = layout.pivot if layout is not None else (0.5, 0.5)
    durations = durations_ms(scenes)
    cells = tuple(
        Cell(
            pad + (i % columns) * (w + pad),
            pad + (i // columns) * (h + pad),
            w,
            h,
            ms,
            s.direction,
            s.pivot if s.pivot is not None else pivot,
        )
        for i, (s, ms) in enumerate(zip(scenes, durations, strict=True))
    )
    rows = _rows(scenes)
    front = layout.forward if layout is not None else 0.0  # model.forward: where S is
    named = direction_names(
        [azimuth(scenes[members[0]].camera.view) - front for members in rows.values()]
    )
    clip = scenes[0].clip
    tags = tuple(
        Tag(f"{clip}_{name}" if clip else name, first, last)
        for name, (first, last, _) in zip(named, direction_runs(scenes, durations), strict=True)
    )
    return Sheet(
        image=image,
        size=(pad + columns * (w + pad), pad + grid["rows"] * (h + pad)),
        source=(grid.get("source_width", w), grid.get("source_height", h)),
        trim=(grid.get("trim_x", 0), grid.get("trim_y", 0)),
        pivot=cells[0].pivot if cells else pivot,
        cells=cells,
        tags=tags,
    )


def frame_fields(sheet: Sheet, c: Cell) -> dict[str, Any]:
    """A cell as both TexturePacker-style layouts (Aseprite's array, Pixi's hash) describe it:
    its rectangle, its trim within the source, and its duration."""
    src_w, src_h = sheet.source
    return {
        "frame": {"x": c.x, "y": c.y, "w": c.w, "h": c.h},
        "rotated": False,
        "trimmed": (c.w, c.h) != (src_w, src_h),
        "spriteSourceSize": {"x": sheet.trim[0], "y": sheet.trim[1], "w": c.w, "h": c.h},
        "sourceSize": {"w": src_w, "h": src_h},
    }


def meta(sheet: Sheet) -> dict[str, Any]:
    return {
        "app": "toonlit",
        "version": "1",
        "image": sheet.image,
        "format": "RGBA8888",
        "size": {"w": sheet.size[0], "h": sheet.size[1]},
        "scale": "1",
    }


def files(sheet: Sheet) -> dict[str, bytes]:
    """Every engine's file of the sheet, by name, as a sheet zip and batch carry them."""
    from service.frames.formats import aseprite, godot, pixi

    return {
        "sheet.json": json.dumps(aseprite.write(sheet), indent=1).encode(),
        "sheet.pixi.json": json.dumps(pixi.write(sheet), indent=1).encode(),
        "sheet.tres": godot.write(sheet, version=4).encode(),
        "sheet.godot3.tres": godot.write(sheet, version=3).encode(),
    }
