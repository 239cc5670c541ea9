"""Texgen (semantics.md section 6) and texel selection and sampling (section 7)."""

from __future__ import annotations

import threading
import weakref
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.gltf.materials import srgb_decode, srgb_encode
from renderer.scene import Texgen, Texture

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]


def texcoords(
    texgen: Texgen,
    pair_colour: tuple[F64, F64],
    uv: tuple[F64 | None, F64 | None],
    fast: bool,
    normal: F64 | None = None,
) -> F64:
    """(s, t) per vertex. Colour sources: s = R/255, t = G/255 of the lit pair colour (8-bit
    values, or the fast floats); no matrix applies. uv sources: the 2x3 matrix times (u, v, 1).
    The normal source: the 2x3 matrix times the eye-space unit normal (x, y, z)."""
    if texgen.source in ("color0", "color1"):
        rgb = pair_colour[0 if texgen.source == "color0" else 1]
        st = rgb[:, :2] if fast else rgb[:, :2] / 255.0
        return np.ascontiguousarray(st, dtype=np.float64)
    if texgen.source == "normal":
        m = np.asarray(texgen.matrix, dtype=np.float64)
        n = pair_colour[0].shape[0]
        nor = normal if normal is not None else np.zeros((n, 3))
        return np.asarray(nor @ m.T)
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


def sample(texture: Texture, st: F64, fast: bool, footprint: F64 | None = None) -> F64:
    """RGBA in 0-255 per coordinate. Hardware/reference accuracy round a linear blend to 8 bits;
    fast accuracy follows the GL sampler (the `gl` rule, no rounding). A glTF material texture
    (min_filter set) is sampled as glTF says (see _sample_material); `footprint` is each
    coordinate's (ds/dx, dt/dx, ds/dy, dt/dy), which picks its mipmap level."""
    if texture.min_filter is not None:
        return _sample_material(texture, st, fast, footprint)
    return _filtered(texture.texels.astype(np.float64), texture, st, texture.filter, fast)


def _filtered(tex: NDArray[Any], texture: Texture, st: F64, filt: str, fast: bool) -> F64:
    """One level's texels `tex` (H, W, 4) sampled at st with `filt` under the texture's wraps."""
    h, w = tex.shape[:2]
    u, v = st[:, 0] * w, st[:, 1] * h
    ws, wt = texture.wraps
    if filt == "nearest":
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
    # the rounding tiers keep whole texel levels; the fast tier keeps GL's filtered value
    texel: F64 = out if fast else np.floor(out + 0.5)
    return texel


# GL's minFilter enums (glTF samplers): NEAREST, LINEAR, then the four mipmapped ones
_MIN_FILTERS = {
    9728: ("nearest", None),
    9729: ("linear", None),
    9984: ("nearest", "nearest"),
    9985: ("linear", "nearest"),
    9986: ("nearest", "linear"),
    9987: ("linear", "linear"),
}


def _sample_material(texture: Texture, st: F64, fast: bool, footprint: F64 | None) -> F64:
    """A glTF material texture as glTF and GL sample it (the GPU does this with an sRGB texture
    format and mipmaps; this is the CPU reference's copy): texels decoded from sRGB to linear
    light before filtering, the level of detail from the coordinate's footprint (GL 4.5
    section 8.14: lambda = log2 of the larger screen-axis extent in texels), magnification by
    the sampler's magFilter (`filter`) where lambda <= 0, minification by its minFilter over a
    pyramid of 2x2 means in linear light, and the result encoded to sRGB again (8 bits unless
    fast)."""
    levels = _pyramid(texture)
    # each level is sampled as the GPU's sampler samples it (_filtered's fast: GL's texel
    # rule, unrounded); the encoded result is rounded once, at the end
    n = st.shape[0]
    lam = np.full(n, -np.inf)
    if footprint is not None:
        size = np.array([texture.width, texture.height], dtype=np.float64)
        ext_x = np.hypot(*(footprint[:, 0:2] * size).T)
        ext_y = np.hypot(*(footprint[:, 2:4] * size).T)
        with np.errstate(divide="ignore"):
            lam = np.log2(np.maximum(ext_x, ext_y))
    within, between = _MIN_FILTERS.get(texture.min_filter or 9987, ("linear", "linear"))
    top = len(levels) - 1
    out = np.empty((n, 4))
    # GL switches to minification at lambda > c, c = 0.5 for a LINEAR magFilter with a
    # NEAREST_MIPMAP_* minFilter (GL 4.5 section 8.15); c = 0 here for all, a sub-texel
    # difference at the switch only
    mag = ~(lam > 0)  # NaN-safe: a degenerate footprint magnifies
    if mag.any():
        out[mag] = _filtered(levels[0], texture, st[mag], texture.filter, True)
    mini = np.flatnonzero(~mag)
    if mini.size:
        lm = lam[mini]
        if between is None:
            d0, d1, frac = np.zeros_like(mini), np.zeros_like(mini), np.zeros(mini.size)
        elif between == "nearest":
            d0 = np.clip(np.ceil(lm + 0.5) - 1, 0, top).astype(np.int64)
            d1, frac = d0, np.zeros(mini.size)
        else:
            base = np.floor(lm)
            d0 = np.clip(base, 0, top).astype(np.int64)
            d1 = np.minimum(d0 + 1, top)
            frac = np.where(lm >= top, 0.0, lm - base)
        got = np.zeros((mini.size, 4))
        for d in np.unique(np.concatenate([d0, d1])):
            for pick, weight in ((d0 == d, 1 - frac), (d1 == d, frac)):
                if pick.any():
                    part = _filtered(levels[int(d)], texture, st[mini[pick]], within, True)
                    got[pick] += part * weight[pick][:, None]
        out[mini] = got
    rgb = srgb_encode(out[:, :3])
    encoded = np.concatenate([rgb, out[:, 3:4]], axis=1) * 255.0
    return encoded if fast else np.floor(encoded + 0.5)


# each material texture's pyramid while its Texture lives (a scene's chunks share it across
# threads; a weak key, so a finished render's pyramids go with its textures)
_PYRAMIDS: weakref.WeakKeyDictionary[Texture, list[NDArray[np.float32]]] = (
    weakref.WeakKeyDictionary()
)
_PYRAMIDS_LOCK = threading.Lock()


def _pyramid(texture: Texture) -> list[NDArray[np.float32]]:
    """The texture's mipmap levels in linear light: level 0 decoded from sRGB (alpha as it
    is), each next level floor(size / 2) on each axis (GL's sizes), a texel the mean of the two
    (or 2x2) texels of the level before that it covers, down to 1x1: a box filter, as
    glGenerateMipmap makes them for an sRGB texture (GL leaves the filter to the driver).
    Kept as float32, as the GPU keeps an sRGB texture's decoded texels at most: 4 bytes a
    component, not 8 (a 4096 x 4096 texture's pyramid is 358 MB so)."""
    with _PYRAMIDS_LOCK:
        known = _PYRAMIDS.get(texture)
        if known is not None:
            return known
        tex = texture.texels.astype(np.float64) / 255.0
        tex[..., :3] = srgb_decode(tex[..., :3])
        levels = [tex.astype(np.float32)]
        while tex.shape[0] > 1 or tex.shape[1] > 1:
            h, w = tex.shape[:2]
            if h > 1:
                tex = (tex[0 : 2 * (h // 2) : 2] + tex[1 : 2 * (h // 2) : 2]) / 2.0
            if w > 1:
                tex = (tex[:, 0 : 2 * (w // 2) : 2] + tex[:, 1 : 2 * (w // 2) : 2]) / 2.0
            levels.append(tex.astype(np.float32))
        _PYRAMIDS[texture] = levels
        return levels
