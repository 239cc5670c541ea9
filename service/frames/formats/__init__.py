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
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from renderer.scene import Scene as RenderScene
from service.frames.meta import _rows, direction_runs, durations_ms
from service.frames.sheet import Grid, page_name


@dataclass(frozen=True)
class Cell:
    x: int  # the cell's rectangle in its page's image
    y: int
    w: int
    h: int
    duration_ms: int
    direction: int
    pivot: tuple[float, float]  # fractions of the source, from its top left
    page: int = 0


@dataclass(frozen=True)
class Page:
    image: str  # the page's sheet image, e.g. sprite_sheet_2.png
    size: tuple[int, int]
    maps: tuple[tuple[str, str], ...] = ()  # (kind, image): the page's normal and depth sheets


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
    start: int = 0  # the tag's cells on earlier pages (a tag that straddles pages: page())


@dataclass(frozen=True)
class Sheet:
    image: str
    size: tuple[int, int]  # the sheet image's width and height
    source: tuple[int, int]  # a cell's size before any trim
    trim: tuple[int, int]  # where the trimmed cell lies in its source
    pivot: tuple[float, float]  # the first cell's (every cell's, but for views' own ground)
    cells: tuple[Cell, ...]
    tags: tuple[Tag, ...]
    pages: tuple[Page, ...] = ()  # every page of the sheet (one: the sheet is one image)
    page_index: int = 0  # which page `image`, `size`, `cells` and `tags` are of (page())

    @property
    def trimmed(self) -> bool:
        return bool(self.cells) and (self.cells[0].w, self.cells[0].h) != self.source

    @property
    def maps(self) -> tuple[tuple[str, str], ...]:
        return self.pages[self.page_index].maps if self.pages else ()

    def page(self, k: int) -> Sheet:
        """Page k alone, as a format of one image describes it: its cells, numbered from 0,
        and its part of each tag (a tag that starts on an earlier page continues here under
        its name)."""
        if len(self.pages) < 2:
            return self
        kept = [i for i, c in enumerate(self.cells) if c.page == k]
        number = {i: n for n, i in enumerate(kept)}
        tags = []
        for t in self.tags:
            span = range(t.first, t.last + 1)
            mine = [number[i] for i in span if i in number]
            if mine:
                before = sum(1 for i in span if self.cells[i].page < k)
                tags.append(Tag(t.name, mine[0], mine[-1], t.start + before))
        return replace(
            self,
            image=self.pages[k].image,
            size=self.pages[k].size,
            cells=tuple(self.cells[i] for i in kept),
            tags=tuple(tags),
            page_index=k,
        )


def describe(scenes: list[RenderScene], grid: Grid, image: str = "sprite_sheet") -> Sheet:
    """The sheet that `grid` (service.frames.sheet.layout_grid's) lays the scenes' frames in."""
    w, h = grid.cell_width, grid.cell_height
    layout = scenes[0].sheet
    pivot = layout.pivot if layout is not None else (0.5, 0.5)
    durations = durations_ms(scenes)
    cells = []
    for i, (s, ms) in enumerate(zip(scenes, durations, strict=True)):
        page, x, y = grid.xy(i)
        p = s.pivot if s.pivot is not None else pivot
        cells.append(Cell(x, y, w, h, ms, s.direction, p, page))
    kinds = layout.maps if layout is not None else ()
    pages = tuple(
        Page(
            page_name(k, image),
            grid.page_size(k),
            tuple((kind, page_name(k, image, kind)) for kind in kinds),
        )
        for k in range(grid.pages)
    )
    rows = _rows(scenes)
    front = layout.forward if layout is not None else 0.0  # model.forward: where S is
    # directions are named within a clip: each clip of animation.clips has them all
    firsts = [members[0] for (k, _), members in rows.items() if k == scenes[0].clip_index]
    named = direction_names([azimuth(scenes[i].camera.view) - front for i in firsts])
    tags = tuple(
        Tag(f"{clip}_{name}" if clip else name, first, last)
        for (first, last, _), name in zip(
            direction_runs(scenes, durations), named * (len(rows) // len(named)), strict=True
        )
        for clip in [scenes[first].clip]
    )
    return Sheet(
        image=pages[0].image,
        size=pages[0].size,
        source=grid.source,
        trim=grid.trim,
        pivot=cells[0].pivot if cells else pivot,
        cells=tuple(cells),
        tags=tags,
        pages=pages,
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
    """The `meta` both JSON layouts carry: the page's image and size, and its maps as
    `normal_map` and `depth_map` (TexturePacker's name for a normal map sheet)."""
    out: dict[str, Any] = {
        "app": "toonlit",
        "version": "1",
        "image": sheet.image,
        "format": "RGBA8888",
        "size": {"w": sheet.size[0], "h": sheet.size[1]},
        "scale": "1",
    }
    for kind, image in sheet.maps:
        out[f"{kind}_map"] = image
    return out


def json_name(stem: str, page: int, suffix: str = ".json") -> str:
    """A JSON layout's file for a page: sheet.json, sheet_2.json, ... (sheet.pixi.json,
    sheet_2.pixi.json, ...)."""
    return f"{stem}{suffix}" if page == 0 else f"{stem}_{page + 1}{suffix}"


def files(sheet: Sheet) -> dict[str, bytes]:
    """Every engine's file of the sheet, by name, as a sheet zip and batch carry them: the JSON
    layouts one a page (each describes one image), Godot's resources one for every page."""
    from service.frames.formats import aseprite, godot, pixi

    out: dict[str, bytes] = {}
    n = max(1, len(sheet.pages))
    for k in range(n):
        page = sheet.page(k)
        out[json_name("sheet", k)] = json.dumps(aseprite.write(page), indent=1).encode()
    for k in range(n):
        packs = [json_name("sheet", j, ".pixi.json") for j in range(n) if j != k] if k == 0 else []
        body = pixi.write(sheet.page(k), packs)
        out[json_name("sheet", k, ".pixi.json")] = json.dumps(body, indent=1).encode()
    out["sheet.tres"] = godot.write(sheet, version=4).encode()
    out["sheet.godot3.tres"] = godot.write(sheet, version=3).encode()
    return out
