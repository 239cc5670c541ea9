"""glTF 2.0 documents to a Mesh: primitives in node-traversal order, concatenated, never merged
(semantics.md section 2)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.errors import LimitError, MeshError
from renderer.gltf.container import (
    INDEX_COMPONENTS,
    Gltf,
    Resolver,
    as_array,
    as_object,
    parse_glb,
    whole,
)
from renderer.gltf.nodes import node_order
from renderer.mesh import (
    F64,
    Mesh,
    MeshLimits,
    check_coordinates,
    check_mesh,
    normalize_rows,
    smooth_normals,
)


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
    if mode == 6:  # fan
        n = idx.size - 2
        if n < 1:
            return np.zeros((0, 3), dtype=np.int64)
        k = np.arange(n)
        return np.stack([idx[k + 1], idx[k + 2], np.full(n, idx[0])], -1)
    names = {0: "points", 1: "lines", 2: "line loop", 3: "line strip"}
    raise MeshError(
        f"primitive mode {mode} ({names.get(mode, 'unknown')}) refused: triangles only", where
    )


def _colors(arr: F64) -> NDArray[np.uint8]:
    if arr.shape[1] == 3:
        arr = np.concatenate([arr, np.ones((arr.shape[0], 1))], axis=1)
    # semantics.md section 2: a vertex colour becomes 8-bit by round(x*255)
    return np.floor(np.clip(arr, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def from_gltf(
    doc: dict[str, Any],
    binary: bytes | None = None,
    *,
    resolver: Resolver | None = None,
    limits: MeshLimits | None = None,
    source: str = "gltf",
) -> Mesh:
    if not isinstance(doc, dict):
        raise MeshError("glTF must be a JSON object", ("mesh", source))
    # no accessor can be longer than a mesh within the limits needs (its indices); without
    # limits (the command line's own files), the 32-bit index range
    max_count = (
        max(limits.max_vertices, 3 * limits.max_triangles) if limits is not None else 2**32 - 1
    )
    g = Gltf(doc, binary, resolver, source, max_count)
    pos_l: list[F64] = []
    nor_l: list[F64] = []
    idx_l: list[NDArray[np.int64]] = []
    extra: dict[str, list[Any]] = {
        k: [] for k in ("COLOR_0", "COLOR_1", "TEXCOORD_0", "TEXCOORD_1")
    }
    base = 0
    for node, world in node_order(g):
        if "mesh" not in node:
            continue
        mesh = g.item("meshes", node["mesh"])
        with np.errstate(over="ignore", invalid="ignore"):
            # a huge scale overflows the determinant; check_coordinates refuses its vertices
            det = np.linalg.det(world[:3, :3])
            normal_m = (
                np.linalg.inv(world[:3, :3]).T
                if math.isfinite(det) and abs(det) > 1e-300
                else np.zeros((3, 3))
            )
        mesh_loc = g.loc("meshes", node["mesh"])
        for p, prim in enumerate(as_array(mesh.get("primitives", []), (*mesh_loc, "primitives"))):
            where = (*mesh_loc, "primitives", p)
            prim = as_object(prim, where)
            mode = whole(prim.get("mode", 4), (*where, "mode"), hi=6)
            if mode not in (4, 5, 6):
                _triangles(mode, np.zeros(0, dtype=np.int64), where)
            attrs = as_object(prim.get("attributes", {}), (*where, "attributes"))
            if "POSITION" not in attrs:
                raise MeshError("primitive has no POSITION", where)
            pos = g.attribute(attrs, "POSITION")
            n = pos.shape[0]
            if limits is not None and base + n > limits.max_vertices:
                raise LimitError(
                    ("mesh",), f"has more than {limits.max_vertices} vertices (the limit)"
                )
            for name in ("NORMAL", *extra):
                if name in attrs:
                    # counted before it is read: every attribute has POSITION's count
                    count = g.item("accessors", attrs[name]).get("count")
                    if count != n:
                        raise MeshError(
                            f"{name} has {count!r} elements but POSITION has {n}",
                            (*where, "attributes", name),
                        )
            if "indices" in prim:
                raw = g.accessor(
                    prim["indices"],
                    as_float=False,
                    types=("SCALAR",),
                    components=INDEX_COMPONENTS,
                    use="indices",
                )
                raw = raw.reshape(-1).astype(np.int64)
                if raw.size and raw.max() >= n:
                    raise MeshError(f"index {int(raw.max())} out of range for {n} vertices", where)
            else:
                raw = np.arange(n, dtype=np.int64)
            tris = _triangles(mode, raw, where)
            with np.errstate(over="ignore", invalid="ignore"):
                world_pos = pos @ world[:3, :3].T + world[:3, 3]
            check_coordinates(world_pos, base)  # before smooth normals square them
            if "NORMAL" in attrs:
                nor = normalize_rows(g.attribute(attrs, "NORMAL") @ normal_m.T)
            else:
                nor = smooth_normals(world_pos, tris.astype(np.uint32))
            pos_l.append(world_pos)
            nor_l.append(nor)
            idx_l.append(tris + base)
            for name, parts in extra.items():
                if name not in attrs:
                    parts.append(None)
                elif name.startswith("COLOR"):
                    parts.append(_colors(g.attribute(attrs, name)))
                else:
                    parts.append(g.attribute(attrs, name))
            base += n
    if not pos_l:
        raise MeshError("contains no triangle primitives in its scene", ("mesh", source))
    sizes = [p.shape[0] for p in pos_l]

    def join(parts: list[Any], width: int, fill: float, dtype: Any) -> Any:
        if all(x is None for x in parts):
            return None
        return np.concatenate(
            [
                x if x is not None else np.full((s, width), fill, dtype=dtype)
                for x, s in zip(parts, sizes, strict=True)
            ]
        ).astype(dtype)

    return check_mesh(
        Mesh(
            positions=np.concatenate(pos_l),
            normals=np.concatenate(nor_l),
            indices=np.concatenate(idx_l).astype(np.uint32),
            # absent colours: opaque white (semantics.md section 2)
            colors0=join(extra["COLOR_0"], 4, 255, np.uint8),
            colors1=join(extra["COLOR_1"], 4, 255, np.uint8),
            uv0=join(extra["TEXCOORD_0"], 2, 0.0, np.float64),
            uv1=join(extra["TEXCOORD_1"], 2, 0.0, np.float64),
            images=g.images(),
        ),
        limits,
    )


def from_glb(
    data: bytes,
    *,
    resolver: Resolver | None = None,
    limits: MeshLimits | None = None,
    source: str = "glb",
) -> Mesh:
    doc, binary = parse_glb(data)
    return from_gltf(doc, binary, resolver=resolver, limits=limits, source=source)
