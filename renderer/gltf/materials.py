"""glTF materials as the GX pipeline reads them: each primitive's base colour as an 8-bit
material colour (material_source "gltf").

The glTF factor is linear; toonlit's texels and registers are 8-bit display values, as the
console's were. So the factor (times COLOR_0, also linear) is sRGB-encoded before it becomes
8 bits, which makes it combine like-for-like with the sRGB texels of the base-colour texture
(glTF 2.0 section 3.9.2: baseColorTexture is sRGB-encoded). Alpha is linear in glTF and stays so.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from renderer.errors import MeshError
from renderer.gltf.container import Gltf, Loc, as_object, is_index, numbers
from renderer.mesh import F64, Material, MaterialTexture

SLOTS = {
    "baseColor": ("pbrMetallicRoughness", "baseColorTexture"),
    "emissive": (None, "emissiveTexture"),
}
TRANSFORM = "KHR_texture_transform"
WEBP = "EXT_texture_webp"
# glTF sampler enums (glTF 2.0 section 5.26)
_NEAREST = {9728, 9984, 9986}  # NEAREST, NEAREST_MIPMAP_NEAREST, NEAREST_MIPMAP_LINEAR
_LINEAR = {9729, 9985, 9987}
_WRAP: dict[int, Literal["clamp", "repeat", "mirror"]] = {
    33071: "clamp",
    33648: "mirror",
    10497: "repeat",
}

WHITE = np.ones(4)


def srgb_encode(linear: F64) -> F64:
    """IEC 61966-2-1: linear [0, 1] to the sRGB-encoded value in [0, 1]."""
    x = np.clip(linear, 0.0, 1.0)
    out: F64 = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return out


def srgb_decode(encoded: F64) -> F64:
    """IEC 61966-2-1: an sRGB-encoded value in [0, 1] to linear light."""
    x = np.clip(encoded, 0.0, 1.0)
    out: F64 = np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4))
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


def read_materials(g: Gltf, warnings: list[str]) -> tuple[Material, ...]:
    out = []
    for m in range(len(g.items("materials"))):
        mat = g.item("materials", m)
        loc = g.loc("materials", m)
        textures = []
        for slot, (parent, name) in SLOTS.items():
            holder = mat
            if parent is not None:
                holder = as_object(mat.get(parent, {}), (*loc, parent))
            if name in holder:
                tloc = (*loc, *((parent,) if parent else ()), name)
                tex = _texture_ref(g, as_object(holder[name], tloc), tloc, warnings)
                if tex is not None:
                    textures.append((slot, tex))
        mode = mat.get("alphaMode", "OPAQUE")
        if mode not in ("OPAQUE", "MASK", "BLEND"):
            raise MeshError(f"must be OPAQUE, MASK or BLEND, not {mode!r}", (*loc, "alphaMode"))
        cutoff = mat.get("alphaCutoff", 0.5)
        if isinstance(cutoff, bool) or not isinstance(cutoff, (int, float)) or not cutoff >= 0:
            raise MeshError("must be a number of at least 0", (*loc, "alphaCutoff"))
        sided = mat.get("doubleSided", False)
        if not isinstance(sided, bool):
            raise MeshError("must be true or false", (*loc, "doubleSided"))
        out.append(Material(tuple(textures), mode, float(cutoff), sided))
    return tuple(out)


def _texture_ref(
    g: Gltf, info: dict[str, Any], loc: Loc, warnings: list[str]
) -> MaterialTexture | None:
    index = info.get("index")
    textures = g.items("textures")
    if not is_index(index, len(textures)):
        raise MeshError(f"names a missing texture {index!r}", (*loc, "index"))
    tex = g.item("textures", index)
    tloc = g.loc("textures", index)
    source = tex.get("source")
    webp = g.extension(tex, WEBP, tloc)
    if webp is not None and "source" in webp:
        source = webp["source"]  # decoded through OpenImageIO, preferred over a fallback
    if source is None:
        warnings.append(f"textures[{index}] has no image toonlit can read: sampled as white")
        return None
    if not is_index(source, len(g.items("images"))):
        raise MeshError(f"names a missing image {source!r}", (*tloc, "source"))
    tex_coord = info.get("texCoord", 0)
    transform = g.extension(info, TRANSFORM, loc)
    if transform is not None and "texCoord" in transform:
        tex_coord = transform["texCoord"]
    if isinstance(tex_coord, bool) or not isinstance(tex_coord, int) or not 0 <= tex_coord < 8:
        raise MeshError("must be a whole number from 0 to 7", (*loc, "texCoord"))
    filt: Literal["nearest", "linear", ""] = ""  # glTF: no sampler, filtering left to the viewer
    wrap: Literal["clamp", "repeat", "mirror"] = "repeat"  # and repeat
    wrap_t: Literal["clamp", "repeat", "mirror"] | None = None
    min_filter = 9987  # LINEAR_MIPMAP_LINEAR, as viewers take a silent sampler
    if "sampler" in tex:
        smp = g.item("samplers", tex["sampler"])
        sloc = g.loc("samplers", tex["sampler"])
        # each code is a whole number looked up in a table: a list or an object is no code
        # (and, unhashable, was a TypeError and a 500)
        mag = _code(smp.get("magFilter"))
        if mag in _NEAREST:
            filt = "nearest"
        elif mag in _LINEAR:
            filt = "linear"
        ws, wt = _code(smp.get("wrapS", 10497)), _code(smp.get("wrapT", 10497))
        if ws not in _WRAP or wt not in _WRAP:
            raise MeshError("wrapS and wrapT must be 33071, 33648 or 10497", sloc)
        wrap = _WRAP[ws]
        wrap_t = _WRAP[wt] if wt != ws else None
        minf = _code(smp.get("minFilter", 9987))
        if minf not in _NEAREST | _LINEAR:
            raise MeshError("minFilter must be 9728, 9729 or 9984-9987", sloc)
        min_filter = int(minf)
    return MaterialTexture(int(source), tex_coord, filt, wrap, wrap_t, min_filter)


def _code(value: Any) -> int | None:
    """A sampler's GL enum as a whole number, None for anything else (a list, an object, a
    boolean, a string)."""
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def texture_transform(g: Gltf, prim: dict[str, Any], slot: str, loc: Loc) -> F64 | None:
    """The 2x3 affine KHR_texture_transform of the primitive's material's texture in `slot`
    (uv' = T R S uv, glTF's KHR_texture_transform), or None."""
    if "material" not in prim:
        return None
    mat = g.item("materials", prim["material"])
    parent, name = SLOTS[slot]
    holder = mat if parent is None else mat.get(parent, {})
    info = holder.get(name) if isinstance(holder, dict) else None
    if not isinstance(info, dict):
        return None
    ext = g.extension(info, TRANSFORM, (*loc, "material"))
    if ext is None:
        return None
    eloc = g.loc("materials", prim["material"], name, "extensions", TRANSFORM)
    offset = numbers(ext.get("offset", [0.0, 0.0]), 2, (*eloc, "offset"))
    scale = numbers(ext.get("scale", [1.0, 1.0]), 2, (*eloc, "scale"))
    (rotation,) = numbers([ext.get("rotation", 0.0)], 1, (*eloc, "rotation"))
    c, s = np.cos(rotation), np.sin(rotation)
    t = np.array([[1, 0, offset[0]], [0, 1, offset[1]], [0, 0, 1]])
    # the extension's prose rotates uv by `rotation` radians counter-clockwise as its texture
    # appears (v down): u' = c u + s v, v' = -s u + c v, as viewers (three.js's setUvTransform)
    # do. Its GLSL listing, mat3(cos, sin, 0, -sin, cos, 0, ...) taken column-major, is the
    # other way round: a known erratum of that text, not what files are authored against.
    r = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    sc = np.array([[scale[0], 0, 0], [0, scale[1], 0], [0, 0, 1]])
    out: F64 = (t @ r @ sc)[:2]
    return out
