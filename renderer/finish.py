"""Sprite finishes applied to a frame's images after the draw: the pixel-art reduction (render
k times larger, then keep each k x k block's majority colour: never a blur), binary alpha, a
limited palette, and the silhouette outline (a ring of ink outside the final alpha mask)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

RGBA = tuple[int, int, int, int]
U8 = NDArray[np.uint8]


@dataclass(frozen=True)
class Finish:
    """downscale: the render's size over the answer's (1: none); alpha_threshold: alpha at or
    above it becomes 255, below it 0 (None: alpha as drawn); palette: at most this many
    colours (0: no limit); silhouette: the ring's colour and width in final pixels."""

    downscale: int = 1
    alpha_threshold: int | None = None
    palette: int = 0
    silhouette: tuple[RGBA, int] | None = None
    fixed_palette: tuple[tuple[int, int, int], ...] = ()  # the colours given (nearest in OKLab)


def downscale_majority(image: U8, k: int) -> U8:
    """Each k x k block becomes the colour (RGBA, all four channels) that fills most of its
    pixels; of colours tied for most, the one met first in the block's row-major order. Hard
    edges stay hard: no colour is made that the render did not draw."""
    return majority_pick(image, k)[0]


def majority_pick(image: U8, k: int) -> tuple[U8, NDArray[np.intp] | None]:
    """downscale_majority, and which pixel of each block (its row-major index in the block)
    gave the block its colour, so that a mask of the image (the mesh's coverage) is reduced
    as the image is; None for k = 1."""
    if k == 1:
        return image, None
    h, w = image.shape[0] // k, image.shape[1] // k
    packed = np.ascontiguousarray(image[: h * k, : w * k]).view(np.uint32)[..., 0]
    blocks = packed.reshape(h, k, w, k).transpose(0, 2, 1, 3).reshape(h * w, k * k)
    winner = np.empty(h * w, dtype=np.uint32)
    picked = np.empty(h * w, dtype=np.intp)
    chunk = max(1, (16 << 20) // (k**4))  # about 16 MB of comparisons at a time
    for at in range(0, h * w, chunk):
        b = blocks[at : at + chunk]
        # for each pixel of a block, how many of the block's pixels share its colour
        counts = (b[:, :, None] == b[:, None, :]).sum(axis=2)
        first_best = counts.argmax(axis=1)  # argmax takes the first of the tied
        winner[at : at + chunk] = b[np.arange(b.shape[0]), first_best]
        picked[at : at + chunk] = first_best
    out: U8 = winner.reshape(h, w).view(np.uint8).reshape(h, w, 4).copy()
    return out, picked.reshape(h, w)


def reduce_mask(mask: NDArray[np.bool_], k: int, picked: NDArray[np.intp] | None) -> Any:
    """A mask of the drawn image reduced as majority_pick reduced the image: each block takes
    the value of the pixel that gave the block its colour."""
    if picked is None:
        return mask
    h, w = picked.shape
    blocks = mask[: h * k, : w * k].reshape(h, k, w, k).transpose(0, 2, 1, 3).reshape(h, w, k * k)
    return np.take_along_axis(blocks, picked[..., None], axis=2)[..., 0]


def threshold_alpha(image: U8, at: int) -> U8:
    """Binary alpha: 255 at or above `at`, else 0, with the colour of a cleared pixel cleared
    too (so that no hidden colour counts against the palette or leaks on resampling)."""
    out = image.copy()
    opaque = out[:, :, 3] >= at
    out[:, :, 3] = np.where(opaque, 255, 0)
    out[~opaque] = 0
    return out


def limit_palette(image: U8, colours: int) -> U8:
    """At most `colours` colours over the opaque pixels, chosen by Pillow's median-cut
    quantiser with dithering off; transparent pixels stay as they are."""
    from PIL import Image

    opaque = image[:, :, 3] > 0
    if not opaque.any():
        return image
    rgb = Image.fromarray(np.ascontiguousarray(image[:, :, :3]), "RGB")
    quantised = rgb.quantize(
        colors=colours, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
    )
    out = image.copy()
    reduced = np.asarray(quantised.convert("RGB"))
    out[opaque, :3] = reduced[opaque]
    return out


def _oklab(rgb: NDArray[np.float64]) -> NDArray[np.float64]:
    """sRGB colours (0-255, rows) in OKLab (Björn Ottosson's perceptual space): distances there
    follow how different colours look, so the nearest palette colour is the one that looks
    nearest."""
    c = rgb / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    lms = lin @ np.array(
        [
            [0.4122214708, 0.2119034982, 0.0883024619],
            [0.5363325363, 0.6806995451, 0.2817188376],
            [0.0514459929, 0.1073969566, 0.6299787005],
        ]
    )
    root = np.cbrt(lms)
    out: NDArray[np.float64] = root @ np.array(
        [
            [0.2104542553, 1.9779984951, 0.0259040371],
            [0.7936177850, -2.4285922050, 0.7827717662],
            [-0.0040720468, 0.4505937099, -0.8086757660],
        ]
    )
    return out


def nearest_palette(image: U8, colours: tuple[tuple[int, int, int], ...]) -> U8:
    """Every opaque pixel becomes the given colour nearest to it in OKLab (the first of ties);
    transparent pixels stay as they are."""
    opaque = image[:, :, 3] > 0
    if not opaque.any() or not colours:
        return image
    pixels = image[opaque, :3]
    distinct, back = np.unique(pixels, axis=0, return_inverse=True)
    lab, pal = _oklab(distinct.astype(np.float64)), _oklab(np.array(colours, np.float64))
    pick = np.argmin(((lab[:, None, :] - pal[None, :, :]) ** 2).sum(axis=2), axis=1)
    out = image.copy()
    out[opaque, :3] = np.array(colours, np.uint8)[pick][back.reshape(-1)]
    return out


def sheet_palette(finals: list[U8], colours: int) -> list[U8]:
    """One palette of at most `colours` over every frame of a sheet, so that a colour does not
    flicker from frame to frame (a palette a frame gave 8-15 colours a frame but 191-343 over the
    sheet): the frames are quantised as one image, stacked, by the same median cut."""
    if len(finals) == 1:
        return [limit_palette(finals[0], colours)]
    stacked = limit_palette(np.concatenate(finals, axis=0), colours)
    out, at = [], 0
    for f in finals:
        out.append(stacked[at : at + f.shape[0]])
        at += f.shape[0]
    return out


def apply(
    images: dict[str, U8],
    finish: Finish,
    palette: bool = True,
    coverage: NDArray[np.bool_] | None = None,
) -> dict[str, U8]:
    """The finish on a frame's images: every image is reduced; the final one is also given its
    silhouette, binary alpha and palette (the others are the pipeline's inputs, kept as
    drawn). `palette=False` leaves a counted palette to `sheet_palette`, over every frame."""
    k = finish.downscale
    picked = None
    out = {}
    for name, img in images.items():  # in the images' order, which answers keep
        if name == "final":
            out[name], picked = majority_pick(img, k)
        else:
            out[name] = downscale_majority(img, k)
    if "final" in out:
        final = out["final"]
        if finish.alpha_threshold is not None:
            final = threshold_alpha(final, finish.alpha_threshold)
        if finish.silhouette is not None:
            from renderer.gl.outline.silhouette import silhouette  # its method's module

            covered = None if coverage is None else reduce_mask(coverage, k, picked)
            final = silhouette(final, *finish.silhouette, covered=covered)
        if finish.fixed_palette:
            final = nearest_palette(final, finish.fixed_palette)
        elif finish.palette and palette:
            final = limit_palette(final, finish.palette)
        out["final"] = final
    return out
