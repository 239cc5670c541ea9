"""The silhouette method: a ring of ink `width` pixels thick outside the figure, drawn on the
final image after any pixel-art reduction (CPU work on the image alone: renderer.finish applies
it), the clean line sprite art uses."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

RGBA = tuple[int, int, int, int]
U8 = NDArray[np.uint8]


def silhouette(image: U8, colour: RGBA, width: int, covered: NDArray[np.bool_] | None = None) -> U8:
    """A ring of `colour` `width` pixels thick outside the figure (the pixels within `width`
    steps of it, diagonal steps included), no ink inside the figure, and the figure's partly
    transparent edge laid over the ink (the coverage of an anti-aliased draw). The figure is
    the alpha mask on a transparent background, else `covered`, the pixels the mesh covers (on
    an opaque background every pixel's alpha is 255)."""
    mask = image[:, :, 3] > 0 if covered is None else covered
    grown = mask.copy()
    for _ in range(width):
        step = grown.copy()
        step[1:] |= grown[:-1]
        step[:-1] |= grown[1:]
        step[:, 1:] |= grown[:, :-1]
        step[:, :-1] |= grown[:, 1:]
        step[1:, 1:] |= grown[:-1, :-1]
        step[1:, :-1] |= grown[:-1, 1:]
        step[:-1, 1:] |= grown[1:, :-1]
        step[:-1, :-1] |= grown[1:, 1:]
        grown = step
    out = image.copy()
    out[grown & ~mask] = colour
    # an anti-aliased edge (samples > 1) is partly transparent inside the ring, and showed the
    # background between body and line (14,000 such pixels on a sheet): the line is laid under
    # it, so the edge blends into the ink instead (a binary mask has no such pixel)
    alpha = image[:, :, 3]
    edge = (alpha > 0) & (alpha < 255)
    if edge.any():
        t = alpha[edge].astype(np.float64)[:, None] / 255.0
        ink = np.array(colour, np.float64)
        body = image[edge].astype(np.float64)
        a_out = t[:, 0] + ink[3] / 255.0 * (1.0 - t[:, 0])
        rgb = (body[:, :3] * t + ink[:3] * (ink[3] / 255.0) * (1.0 - t)) / np.maximum(
            a_out[:, None], 1e-9
        )
        out[edge, :3] = np.clip(np.rint(rgb), 0, 255).astype(np.uint8)
        out[edge, 3] = np.clip(np.rint(a_out * 255.0), 0, 255).astype(np.uint8)
    return out
