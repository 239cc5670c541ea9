"""A request's frames as one image: the sprite sheet (its grid, rows by direction when the
request has several animation times) and the animated PNG."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from renderer.gl.draw import Frame
from renderer.scene import Scene as RenderScene
from renderer.scene import SheetLayout


def grid_shape(frames: int, columns: int | None, layout_columns: int | None) -> tuple[int, int]:
    """A sheet's columns and rows: the layout's columns, else `columns` (a request's times, so
    that its rows are directions), else as square as it goes; never wider than the frames (a
    1-frame sheet of columns 64 at 4096 px was a 262,208 px wide allocation)."""
    cols = min(layout_columns or columns or math.ceil(math.sqrt(frames)), frames)
    return cols, math.ceil(frames / cols)


def sprite_sheet(
    images: list[np.ndarray], columns: int | None = None, layout: SheetLayout | None = None
) -> tuple[np.ndarray, dict[str, int]]:
    """The frames in a grid, row by row: `columns` a row (a request's times, so that its rows
    are directions), else as square as it goes; empty cells transparent. `layout` may set the
    columns, pad the cells and trim each to the union of every cell's content (the grid then
    names the trimmed rectangle of the source, `trim_x` and `trim_y`)."""
    layout = layout or SheetLayout()
    n = len(images)
    columns, rows = grid_shape(n, columns, layout.columns)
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
    pad = layout.padding
    sheet = np.zeros((pad + rows * (h + pad), pad + columns * (w + pad), 4), dtype=np.uint8)
    for i, img in enumerate(images):
        r, c = divmod(i, columns)
        y, x = pad + r * (h + pad), pad + c * (w + pad)
        sheet[y : y + h, x : x + w] = img[y0 : y0 + h, x0 : x0 + w]
    grid = {"columns": columns, "rows": rows, "cell_width": w, "cell_height": h, "frames": n}
    # the ground pivot and the model's facing lay nothing out
    if replace(layout, ground=False, forward=0.0) != SheetLayout():
        grid |= {
            "padding": pad,
            "source_width": src_w,
            "source_height": src_h,
            "trim_x": x0,
            "trim_y": y0,
        }
    return sheet, grid


def sheet_columns(scenes: list[RenderScene]) -> int | None:
    """A sheet's columns: the request's animation times when it has several (rows are then its
    directions), else None (the square grid of views and turntables)."""
    directions = max(s.direction for s in scenes) + 1
    if len(scenes) > directions:
        return len(scenes) // directions
    return None


def sheet_png(
    frames: list[Frame], columns: int | None = None, layout: SheetLayout | None = None
) -> tuple[bytes, dict[str, int]]:
    """The sprite sheet of the frames' final images, as PNG, and its grid."""
    from renderer.images import encode_png

    sheet, grid = sprite_sheet([f.images["final"] for f in frames], columns, layout)
    return encode_png(sheet), grid


def animation_png(frames: list[Frame], frame_ms: int | list[int] | None = None) -> bytes:
    """The frames' final images as an animated PNG (renderer.images.encode_apng): 100 ms a
    frame, or each frame's own time."""
    from renderer.images import APNG_FRAME_MS, encode_apng

    return encode_apng([f.images["final"] for f in frames], frame_ms or APNG_FRAME_MS)
