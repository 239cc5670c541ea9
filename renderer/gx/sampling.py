"""Texgen (semantics.md section 6) and texel selection and sampling (section 7)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from renderer.scene import Texgen, Texture

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


def texcoords(
    texgen: Texgen, pair_colour: tuple[F64, F64], uv: tuple[F64 | None, F64 | None], fast: bool
) -> F64:
    """(s, t) per vertex. Colour sources: s = R/255, t = G/255 of the lit pair colour (8-bit
    values, or the fast floats); no matrix applies. uv sources: the 2x3 matrix times (u, v, 1)."""
    if texgen.source in ("color0", "color1"):
        rgb = pair_colour[0 if texgen.source == "color0" else 1]
        st = rgb[:, :2] if fast else rgb[:, :2] / 255.0
        return np.ascontiguousarray(st, dtype=np.float64)
    src = uv[0 if texgen.source == "uv0" else 1]
    n = pair_colour[0].shape[0]
    if src is None:
        src = np.zeros((n, 2))
    m = np.asarray(texgen.matrix, dtype=np.float64)
    return np.asarray(src @ m[:, :2].T + m[:, 2][None, :])


def wrap(i: I64, size: int, mode: str) -> I64:
    """Wrap applies to integer texel indices (semantics.md section 7)."""
    if mode == "clamp":
        return np.clip(i, 0, size - 1)
    if mode == "repeat":
        return np.mod(i, size)
    period = np.mod(i, 2 * size)  # mirror
    return np.where(period < size, period, 2 * size - 1 - period)


def nearest_index(u: F64, rule: str) -> I64:
    """seed: floor(u + 0.5), which reproduces the seed's table [0062]; gl: floor(u)."""
    return np.floor(u + 0.5 if rule == "seed" else u).astype(np.int64)


def linear_indices(u: F64) -> tuple[I64, I64, F64]:
    """u' = u - 0.5, i0 = floor(u'), f = u' - i0 (the seed's table [0063])."""
    up = u - 0.5
    i0 = np.floor(up)
    return i0.astype(np.int64), i0.astype(np.int64) + 1, up - i0


def selected_texel(texture: Texture, st: F64, fast: bool) -> I64:
    """The texel (i, j) the coordinate selects: the nearest texel, or for linear filtering the
    first texel (i0, j0) of the blend, wrapped."""
    rule = "gl" if fast else texture.texel_rule
    u, v = st[:, 0] * texture.width, st[:, 1] * texture.height
    if texture.filter == "nearest":
        i, j = nearest_index(u, rule), nearest_index(v, rule)
    else:
        i, j = linear_indices(u)[0], linear_indices(v)[0]
    ws, wt = texture.wraps
    return np.stack([wrap(i, texture.width, ws), wrap(j, texture.height, wt)], -1)


def sample(texture: Texture, st: F64, fast: bool) -> F64:
    """RGBA in 0-255 per coordinate. Hardware/reference accuracy round a linear blend to 8 bits;
    fast accuracy follows the GL sampler (the `gl` rule, no rounding)."""
    tex = texture.texels.astype(np.float64)
    w, h = texture.width, texture.height
    u, v = st[:, 0] * w, st[:, 1] * h
    ws, wt = texture.wraps
    if texture.filter == "nearest":
        rule = "gl" if fast else texture.texel_rule
        i = wrap(nearest_index(u, rule), w, ws)
        j = wrap(nearest_index(v, rule), h, wt)
        return tex[j, i]
    i0, i1, fu = linear_indices(u)
    j0, j1, fv = linear_indices(v)
    i0, i1 = wrap(i0, w, ws), wrap(i1, w, ws)
    j0, j1 = wrap(j0, h, wt), wrap(j1, h, wt)
    fu, fv = fu[:, None], fv[:, None]
    out = (tex[j0, i0] * (1 - fu) + tex[j0, i1] * fu) * (1 - fv) + (
        tex[j1, i0] * (1 - fu) + tex[j1, i1] * fu
    ) * fv
    return out if fast else np.floor(out + 0.5)
