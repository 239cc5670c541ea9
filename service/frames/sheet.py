"""A request's frames as one image: the sprite sheet (its grid, rows by direction when the
request has several animation times) and the animated PNG."""

from __future__ import annotations

import math

import numpy as np

from renderer.gl.draw import Frame
from renderer.scene import Scene as RenderScene


def sprite_sheet(
    images: list[np.ndarray], columns: int | None = None
) -> tuple[np.ndarray, dict[str, int]]:
    """The frames in a grid, row by row: `columns` a row (a request's times, so that its rows
    are directions), else as square as it goes; empty cells transparent."""
    n = len(images)
    columns = columns or math.ceil(math.sqrt(n))
    rows = math.ceil(n / columns)
    h, w = images[0].shape[:2]
    sheet = np.zeros((rows * h, columns * w, 4), dtype=np.uint8)
    for i, img in enumerate(images):
        r, c = divmod(i, columns)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = img
    grid = {"columns": columns, "rows": rows, "cell_width": w, "cell_height": h, "frames": n}
    return sheet, grid


def sheet_columns(scenes: list[RenderScene]) -> int | None:
    """A sheet's columns: the request's animation times when it has several (rows are then its
    directions), else None (the square grid of views and turntables)."""
    directions = max(s.direction for s in scenes) + 1
    if len(scenes) > directions:
        return len(scenes) // directions
    return None


def sheet_png(frames: list[Frame], columns: int | None = None) -> tuple[bytes, dict[str, int]]:
    """The sprite sheet of the frames' final images, as PNG, and its grid."""
    from renderer.images import encode_png

    sheet, grid = sprite_sheet([f.images["final"] for f in frames], columns)
    return encode_png(sheet), grid


def animation_png(frames: list[Frame], frame_ms: int | list[int] | None = None) -> bytes:
    """The frames' final images as an animated PNG (renderer.images.encode_apng): 100 ms a
    frame, or each frame's own time."""
    from renderer.images import APNG_FRAME_MS, encode_apng

    return encode_apng([f.images["final"] for f in frames], frame_ms or APNG_FRAME_MS)
