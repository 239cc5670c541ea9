"""One glTF primitive's geometry: its attributes as floats (from accessors or a Draco stream)
and its triangles, line segments or points by its mode."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.errors import LimitError, MeshError
from renderer.gltf import compression, materials
from renderer.gltf.container import (
    ATTRIBUTE_TYPES,
    COMPONENTS,
    INDEX_COMPONENTS,
    TYPE_SIZE,
    Gltf,
    Loc,
    as_object,
    whole,
)
from renderer.mesh import F64, Material

EXTRA = ("COLOR_0", "COLOR_1", "TEXCOORD_0", "TEXCOORD_1")


def elements(
    mode: int, idx: NDArray[np.int64], where: Loc
) -> tuple[NDArray[np.int64], NDArray[np.int64] | None, NDArray[np.int64] | None]:
    """A primitive's triangles (T, 3), line segments (L, 2) and points (P,) by its mode."""
    if mode >= 4:
        return _triangles(mode, idx, where), None, None
    empty = np.zeros((0, 3), dtype=np.int64)
    if mode == 0:
        return empty, None, idx
    if mode == 1:
        if idx.size % 2:
            raise MeshError(f"line list of {idx.size} indices is not a multiple of 2", where)
        return empty, idx.reshape(-1, 2), None
    if idx.size < 2:
        return empty, np.zeros((0, 2), dtype=np.int64), None
    ends = np.roll(idx, -1) if mode == 2 else idx[1:]  # loop closes back to the first
    starts = idx if mode == 2 else idx[:-1]
    return empty, np.stack([starts, ends], -1), None


def _triangles(
    mode: int, idx: NDArray[np.int64], where: tuple[str | int, ...]
) -> NDArray[np.int64]:
    if mode == 4:
        if idx.size % 3:
            raise MeshError(f"triangle list of {idx.size} indices is not a multiple of 3", where)
        return idx.reshape(-1, 3)
    if mode == 5:  # strip: keep the winding of every triangle (glTF 2.0 section 3.7.2.1)
        n = idx.size - 2
        if n < 1:
            return np.zeros((0, 3), dtype=np.int64)
        k = np.arange(n)
        odd = k % 2
        return np.stack([idx[k], idx[k + 1 + odd], idx[k + 2 - odd]], -1)
    # 6, fan (elements() gives the others, and whole() bounds the mode at 6)
    n = idx.size - 2
    if n < 1:
        return np.zeros((0, 3), dtype=np.int64)
    k = np.arange(n)
    return np.stack([idx[k + 1], idx[k + 2], np.full(n, idx[0])], -1)


def colors(arr: F64) -> NDArray[np.uint8]:
    if arr.shape[1] == 3:
        arr = np.concatenate([arr, np.ones((arr.shape[0], 1))], axis=1)
    return materials.to_byte(arr)


@dataclass
class Geometry:
    pos: F64
    nor: F64 | None
    indices: NDArray[np.int64]
    extra: dict[str, Any]  # COLOR_n as 8-bit, TEXCOORD_n as floats; None where absent
    color0: F64 | None  # COLOR_0 as linear floats, for material colours


_DTYPE_SCALE = {np.dtype(dt): scale for dt, scale in COMPONENTS.values() if scale is not None}


def read_primitive(g: Gltf, prim: dict[str, Any], where: Loc, max_vertices: int) -> Geometry:
    attrs = as_object(prim.get("attributes", {}), (*where, "attributes"))
    if "POSITION" not in attrs:
        raise MeshError("primitive has no POSITION", where)
    draco = g.extension(prim, compression.DRACO, where)
    decoded: dict[str, F64] = {}
    raw_indices = None
    pos_acc = g.item("accessors", attrs["POSITION"])
    if draco is not None:
        dloc = (*where, "extensions", compression.DRACO)
        n = whole(pos_acc.get("count"), (*g.loc("accessors", attrs["POSITION"]), "count"))
        if n > max_vertices:
            raise LimitError(("mesh",), f"has more than {max_vertices} vertices (the limit)")
        n_idx = None
        if "indices" in prim:
            iacc = g.item("accessors", prim["indices"])
            n_idx = whole(
                iacc.get("count"), (*g.loc("accessors", prim["indices"]), "count"), hi=g.max_count
            )
        memo_key = ("draco", *dloc)
        if g.memo is not None and memo_key in g.memo:
            dmesh, raw_indices = g.memo[memo_key]  # decoded for an earlier pose
        else:
            g.charge(n, 48, dloc)
            g.charge(n_idx or 0, 4, dloc)
            view, _ = g.buffer_view(draco.get("bufferView"))
            dmesh, raw_indices = compression.decode_draco(
                bytes(view), points=n, indices=n_idx, loc=dloc
            )
            if g.memo is not None:
                g.memo[memo_key] = (dmesh, raw_indices)
        ids = as_object(draco.get("attributes", {}), (*dloc, "attributes"))
        for name, uid in ids.items():
            if name not in attrs:
                continue
            data = compression.draco_attribute(dmesh, uid, (*dloc, "attributes", name))
            acc = g.item("accessors", attrs[name])
            aloc = (*g.loc("accessors", attrs[name]), "type")
            kind = acc.get("type")
            width = TYPE_SIZE.get(kind, 0) if isinstance(kind, str) else 0
            wanted = ATTRIBUTE_TYPES.get(name)
            if wanted is not None and acc.get("type") not in wanted:
                raise MeshError(
                    f"is {acc.get('type')!r}; {name} must be {' or '.join(wanted)}", aloc
                )
            if data.shape[1] != width:
                raise MeshError(
                    f"the Draco attribute {uid} has {data.shape[1]} components but the "
                    f"{name} accessor is {acc.get('type')!r}",
                    (*dloc, "attributes", name),
                )
            if data.shape[0] != acc.get("count"):
                raise MeshError(
                    f"the Draco stream decodes {data.shape[0]} values for {name} but its "
                    f"accessor says {acc.get('count')!r}",
                    (*dloc, "attributes", name),
                )
            # the accessor says what the decoded values are (KHR_mesh_quantization: SHORT
            # positions, normalized or not); DracoPy hands them over as floats of the integers
            ctype = acc.get("componentType")
            comp = COMPONENTS.get(ctype) if isinstance(ctype, int) else None
            scale = comp[1] if comp is not None else _DTYPE_SCALE.get(data.dtype)
            values = data.astype(np.float64)
            if acc.get("normalized") and scale is not None:
                values = values / scale
                if ctype in (5120, 5122):
                    values = np.maximum(values, -1.0)  # glTF: signed normalised values clamp
            if not np.isfinite(values).all():
                raise MeshError("decodes to a NaN or infinite value", (*dloc, "attributes", name))
            decoded[name] = values
    elif "bufferView" not in pos_acc and "sparse" not in pos_acc:
        whole(
            pos_acc.get("count", 0),
            (*g.loc("accessors", attrs["POSITION"]), "count"),
            hi=g.max_count,
        )
        # an accessor without a bufferView reads as zeros: for POSITION that is a blank image
        raise MeshError(
            f"accessors[{attrs['POSITION']}] has no data (no bufferView, no sparse values, and "
            f"the primitive has no {compression.DRACO})",
            (*where, "attributes", "POSITION"),
        )

    def attribute(name: str) -> F64:
        return decoded[name] if name in decoded else g.attribute(attrs, name)

    pos = attribute("POSITION")
    n = pos.shape[0]
    for name in ("NORMAL", *EXTRA):
        if name in attrs and name not in decoded:
            # counted before it is read: every attribute has POSITION's count
            count = g.item("accessors", attrs[name]).get("count")
            if count != n:
                raise MeshError(
                    f"{name} has {count!r} elements but POSITION has {n}",
                    (*where, "attributes", name),
                )
    if raw_indices is None:
        if "indices" in prim:
            raw = g.accessor(
                prim["indices"],
                as_float=False,
                types=("SCALAR",),
                components=INDEX_COMPONENTS,
                use="indices",
            )
            raw_indices = raw.reshape(-1).astype(np.int64)
            if raw_indices.size and raw_indices.max() >= n:
                raise MeshError(
                    f"index {int(raw_indices.max())} out of range for {n} vertices", where
                )
        else:
            raw_indices = np.arange(n, dtype=np.int64)
    extra: dict[str, Any] = {}
    color0 = None
    for name in EXTRA:
        if name not in attrs:
            extra[name] = None
            continue
        arr = attribute(name)
        if name.startswith("COLOR"):
            if name == "COLOR_0":
                color0 = arr
            extra[name] = colors(arr)
        else:
            extra[name] = arr
    nor = attribute("NORMAL") if "NORMAL" in attrs else None
    return Geometry(pos, nor, raw_indices, extra, color0)


def material_uv(
    g: Gltf,
    prim: dict[str, Any],
    mats: tuple[Material, ...],
    slot: str,
    geo: Geometry,
    where: Loc,
) -> F64 | None:
    """The texture coordinates the primitive's `slot` texture reads: TEXCOORD_n, with the
    texture's KHR_texture_transform applied (affine, so per vertex is the same as per pixel)."""
    material = prim.get("material")
    tex = mats[material].texture(slot) if material is not None else None
    if tex is None:
        return None
    name = f"TEXCOORD_{tex.tex_coord}"
    attrs = as_object(prim.get("attributes", {}), (*where, "attributes"))
    if name not in attrs:
        raise MeshError(
            f"its material's {slot} texture reads {name}, which the primitive lacks",
            (*where, "attributes"),
        )
    uv = geo.extra.get(name)
    if uv is None:
        if g.item("accessors", attrs[name]).get("count") != geo.pos.shape[0]:
            raise MeshError("count differs from POSITION's", (*where, "attributes", name))
        uv = g.accessor(attrs[name], types=("VEC2",), use=name)
    a = materials.texture_transform(g, prim, slot, where)
    if a is None:
        return np.asarray(uv, dtype=np.float64)
    out: F64 = uv @ a[:, :2].T + a[:, 2]
    return out
