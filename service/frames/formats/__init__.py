"""The sheet's engine formats, one module a format, each a pure function of one description of
the sheet (`describe`): its cells, their durations and directions, the pivot and the tags. Adding
an engine adds one module here and one line to `FILES`."""

from __future__ import annotations

from dataclasses import dataclass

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
    pivot: tuple[float, float]  # fractions of the source, from its top left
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
    durations = durations_ms(scenes)
    cells = tuple(
        Cell(
            pad + (i % columns) * (w + pad),
            pad + (i // columns) * (h + pad),
            w,
            h,
            ms,
            s.direction,
        )
        for i, (s, ms) in enumerate(zip(scenes, durations, strict=True))
    )
    tags = tuple(
        Tag(f"direction_{d}", first, last)
        for d, (first, last, _) in zip(
            _rows(scenes), direction_runs(scenes, durations), strict=True
        )
    )
    return Sheet(
        image=image,
        size=(pad + columns * (w + pad), pad + grid["rows"] * (h + pad)),
        source=(grid.get("source_width", w), grid.get("source_height", h)),
        trim=(grid.get("trim_x", 0), grid.get("trim_y", 0)),
        pivot=layout.pivot if layout is not None else (0.5, 0.5),
        cells=cells,
        tags=tags,
    )
