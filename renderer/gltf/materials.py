"""glTF materials as the GX pipeline reads them: each primitive's base colour as an 8-bit
material colour (material_source "gltf").

The glTF factor is linear; toonlit's texels and registers are 8-bit display values, as the
console's were. So the factor (times COLOR_0, also linear) is sRGB-encoded before it becomes
8 bits, which makes it combine like-for-like with the sRGB texels of the base-colour texture
(glTF 2.0 section 3.9.2: baseColorTexture is sRGB-encoded). Alpha is linear in glTF and stays so.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.errors import MeshError
from renderer.gltf.container import Gltf, Loc, as_object, numbers
from renderer.mesh import F64

WHITE = np.ones(4)


def srgb_encode(linear: F64) -> F64:
    """IEC 61966-2-1: linear [0, 1] to the sRGB-encoded value in [0, 1]."""
    x = np.clip(linear, 0.0, 1.0)
    out: F64 = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return out


def to_byte(x: F64) -> NDArray[np.uint8]:
    """semantics.md section 2's rule for a vertex colour: round(x * 255)."""
    return np.floor(np.clip(x, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def base_color_factor(g: Gltf, prim: dict[str, Any], loc: Loc) -> F64:
    """The primitive's material's baseColorFactor; glTF's default material (white) when the
    primitive names none."""
    if "material" not in prim:
        return WHITE
    mat = g.item("materials", prim["material"])
    mloc = g.loc("materials", prim["material"])
    pbr = as_object(mat.get("pbrMetallicRoughness", {}), (*mloc, "pbrMetallicRoughness"))
    if "baseColorFactor" not in pbr:
        return WHITE
    f = numbers(pbr["baseColorFactor"], 4, (*mloc, "pbrMetallicRoughness", "baseColorFactor"))
    if np.any(f < 0) or np.any(f > 1):
        raise MeshError("must lie in [0, 1]", (*mloc, "pbrMetallicRoughness", "baseColorFactor"))
    return f


def material_colors(factor: F64, color0: F64 | None, n: int) -> NDArray[np.uint8]:
    """(n, 4) 8-bit material colours: sRGB(factor.rgb x COLOR_0.rgb), factor.a x COLOR_0.a.
    `color0` is the linear COLOR_0 as floats (VEC3 or VEC4), or None."""
    lin = np.broadcast_to(factor, (n, 4)).copy()
    if color0 is not None:
        lin[:, :3] *= color0[:, :3]
        if color0.shape[1] == 4:
            lin[:, 3] *= color0[:, 3]
    lin[:, :3] = srgb_encode(lin[:, :3])
    return to_byte(lin)
