"""A request's frames as sheet images: the grid (rows by direction when the request has several
animation times, a row a clip and direction with animation.clips), wrapped within
`sheet.max_size` and continued on further pages past it; and the animated PNG."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from renderer.gl.draw import Frame
from renderer.scene import Scene as RenderScene
from renderer.scene import SheetLayout

DEFAULT_MAX_SIZE = 4096  # schemas.frames.Sheet.max_size's default


def grid_shape(frames: int, columns: int | None, layout_columns: int | None) -> tuple[int, int]:
    """A sheet's columns and rows: the layout's columns, else `columns` (a request's times, so
    that its rows are directions), else as square as it goes; never wider than the frames (a
    1-frame sheet of columns 64 at 4096 px was a 262,208 px wide allocation)."""
    cols = min(layout_columns or columns or math.ceil(math.sqrt(frames)), frames)
    return cols, math.ceil(frames / cols)


@dataclass(frozen=True)
class Places:
    """Where each frame's cell lies: (page, column, row), the grid's columns, and each page's
    rows."""

    cells: tuple[tuple[int, int, int], ...]
    columns: int
    page_rows: tuple[int, ...]


def place(
    runs: list[int],
    cell: tuple[int, int],
    padding: int,
    columns: int,
    max_size: int = DEFAULT_MAX_SIZE,
    break_runs: bool = False,
) -> Places:
    """The cells of `runs` (each tag's frame count, in order) in rows of `columns`, as many
    as fit within `max_size` with the padding; rows past a page's height continue on the next
    page. A run that starts a row and fits on one page never straddles two; with `break_runs`
    (several clips) each run starts a row of its own. A sheet within max_size lays out as
    grid_shape's rows, frame after frame."""
    w, h = cell
    columns = max(1, min(columns, (max_size - padding) // (w + padding)))
    per_page = max(1, (max_size - padding) // (h + padding))
    page = row = col = 0
    rows = [0]
    out: list[tuple[int, int, int]] = []

    def next_row() -> None:
        nonlocal page, row, col
        col, row = 0, row + 1
        if row == per_page:
            page, row = page + 1, 0
            rows.append(0)

    for n in runs:
        if col == columns or (break_runs and col):
            next_row()
        need = math.ceil(n / columns)
        if col == 0 and row and need <= per_page and row + need > per_page:
            page, row = page + 1, 0
            rows.append(0)
        for _ in range(n):
            if col == columns:
                next_row()
            out.append((page, col, row))
            rows[page] = max(rows[page], row + 1)
            col += 1
    return Places(tuple(out), columns, tuple(rows))


@dataclass(frozen=True)
class Grid:
    """A laid-out sheet: every cell's page and position, the cells' size and trim, and what
    frames.json reports of it (`meta`)."""

    places: Places
    cell_width: int
    cell_height: int
    padding: int
    source: tuple[int, int]
    trim: tuple[int, int]
    laid: bool  # a layout was asked for (columns, padding, trim, pivot...): reported in full

    @property
    def columns(self) -> int:
        return self.places.columns

    @property
    def pages(self) -> int:
        return len(self.places.page_rows)

    def xy(self, i: int) -> tuple[int, int, int]:
        """Frame i's page and the top left of its cell in that page's image."""
        page, col, row = self.places.cells[i]
        pad = self.padding
        return page, pad + col * (self.cell_width + pad), pad + row * (self.cell_height + pad)

    def page_size(self, page: int) -> tuple[int, int]:
        pad = self.padding
        rows = self.places.page_rows[page]
        return pad + self.columns * (self.cell_width + pad), pad + rows * (self.cell_height + pad)

    def meta(self) -> dict[str, int]:
        """frames.json's grid (rows: the first page's)."""
        grid = {
            "columns": self.columns,
            "rows": self.places.page_rows[0],
            "cell_width": self.cell_width,
            "cell_height": self.cell_height,
            "frames": len(self.places.cells),
        }
        if self.laid:
            grid |= {
                "padding": self.padding,
                "source_width": self.source[0],
                "source_height": self.source[1],
                "trim_x": self.trim[0],
                "trim_y": self.trim[1],
            }
        if self.pages > 1:
            grid["pages"] = self.pages
        return grid


def page_name(page: int, image: str = "sprite_sheet", kind: str = "") -> str:
    """A page's file: sprite_sheet.png, sprite_sheet_2.png, ...; a map's sprite_sheet_normal.png,
    sprite_sheet_normal_2.png, ..."""
    stem = f"{image}_{kind}" if kind else image
    return f"{stem}.png" if page == 0 else f"{stem}_{page + 1}.png"


def runs_of(scenes: list[RenderScene]) -> list[int]:
    """Each tag's frame count, in frame order (service.frames.meta._rows)."""
    from service.frames.meta import _rows

    return [len(members) for members in _rows(scenes).values()]


def layout_grid(
    scenes: list[RenderScene], images: list[np.ndarray], layout: SheetLayout | None = None
) -> Grid:
    """The sheet of the scenes' frames (`images`, their final images): columns (sheet.columns,
    else the request's times, else a square grid), the trim (the union of every cell's
    content) and the pages."""
    layout = layout or SheetLayout()
    n = len(images)
    cols, _ = grid_shape(n, sheet_columns(scenes), layout.columns)
    src_h, src_w = images[0].shape[:2]
    x0, y0, w, h = 0, 0, src_w, src_h
    if layout.trim:
        seen = np.zeros((src_h, src_w), dtype=bool)
        for img in images:
            seen |= img[:, :, 3] > 0
        ys, xs = np.flatnonzero(seen.any(axis=1)), np.flatnonzero(seen.any(axis=0))
        if ys.size:  # nothing drawn: nothing to trim to
            x0, y0 = int(xs[0]), int(ys[0])
            w, h = int(xs[-1]) - x0 + 1, int(ys[-1]) - y0 + 1
    clips = len({s.clip_index for s in scenes}) > 1
    places = place(runs_of(scenes), (w, h), layout.padding, cols, layout.max_size, clips)
    # the ground pivot, the model's facing, the maps and a page size that the sheet stays
    # within lay nothing out
    plain = replace(layout, ground=False, forward=0.0, maps=(), max_size=DEFAULT_MAX_SIZE)
    return Grid(places, w, h, layout.padding, (src_w, src_h), (x0, y0), plain != SheetLayout())


def sprite_sheet(
    grid: Grid,
    images: list[np.ndarray],
    channels: int = 4,
    dtype: Any = np.uint8,
    fill: int = 0,
) -> list[np.ndarray]:
    """Each page's image: the frames' `images` in their cells (trimmed as the grid says), the
    rest `fill` (transparent)."""
    pages = []
    for p in range(grid.pages):
        w, h = grid.page_size(p)
        pages.append(np.full((h, w, channels), fill, dtype=dtype))
    x0, y0 = grid.trim
    cw, ch = grid.cell_width, grid.cell_height
    for i, img in enumerate(images):
        p, x, y = grid.xy(i)
        pages[p][y : y + ch, x : x + cw] = img[y0 : y0 + ch, x0 : x0 + cw].reshape(ch, cw, -1)
    return pages


def sheet_columns(scenes: list[RenderScene]) -> int | None:
    """A sheet's columns: the request's animation times when it has several (rows are then its
    directions; with animation.clips the longest clip's), else None (the square grid of views
    and turntables)."""
    directions = max(s.direction for s in scenes) + 1
    if len(scenes) > directions:
        return max(runs_of(scenes))
    return None


def sheet_png(scenes: list[RenderScene], frames: list[Frame]) -> tuple[list[bytes], Grid]:
    """The sprite sheet of the frames' final images, a PNG a page, and its grid."""
    from renderer.images import encode_png

    finals = [f.images["final"] for f in frames]
    grid = layout_grid(scenes, finals, scenes[0].sheet)
    return [encode_png(page) for page in sprite_sheet(grid, finals)], grid


def animation_png(frames: list[Frame], frame_ms: int | list[int] | None = None) -> bytes:
    """The frames' final images as an animated PNG (renderer.images.encode_apng): 100 ms a
    frame, or each frame's own time."""
    from renderer.images import APNG_FRAME_MS, encode_apng

    return encode_apng([f.images["final"] for f in frames], frame_ms or APNG_FRAME_MS)
