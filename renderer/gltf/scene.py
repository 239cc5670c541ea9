"""glTF 2.0 documents to a Mesh: primitives in node-traversal order, concatenated, never merged
(semantics.md section 2)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.errors import LimitError, MeshError
from renderer.gltf import animation, compression, deform, materials
from renderer.gltf.container import (
    COMPONENTS,
    INDEX_COMPONENTS,
    SUPPORTED_EXTENSIONS,
    Gltf,
    Loc,
    Resolver,
    as_array,
    as_object,
    parse_glb,
    whole,
)
from renderer.gltf.nodes import Hierarchy
from renderer.mesh import (
    F64,
    FileCamera,
    Material,
    Mesh,
    MeshLimits,
    Primitive,
    check_coordinates,
    check_mesh,
    normalize_rows,
    smooth_normals,
)

MODE_NAMES = {0: "points", 1: "lines", 2: "line loop", 3: "line strip"}
EXTRA = ("COLOR_0", "COLOR_1", "TEXCOORD_0", "TEXCOORD_1")


@dataclass(frozen=True)
class GltfOptions:
    """What a scene asks of the loader: morph weights by mesh index (overriding the file's),
    one animation sample (index, seconds), and whether to build material colours."""

    morph_weights: Mapping[int, tuple[float, ...]] = field(default_factory=dict)
    animation: tuple[int, float] | None = None
    material_colors: bool = False
    material_slots: frozenset[str] = frozenset()  # material textures asked for: their uvs


def _elements(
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
    if mode == 6:  # fan
        n = idx.size - 2
        if n < 1:
            return np.zeros((0, 3), dtype=np.int64)
        k = np.arange(n)
        return np.stack([idx[k + 1], idx[k + 2], np.full(n, idx[0])], -1)
    raise MeshError(
        f"primitive mode {mode} ({MODE_NAMES.get(mode, 'unknown')}) is not drawn", where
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
    options: GltfOptions | None = None,
) -> Mesh:
    if not isinstance(doc, dict):
        raise MeshError("glTF must be a JSON object", ("mesh", source))
    opts = options or GltfOptions()
    # no accessor can be longer than a mesh within the limits needs (its indices); without
    # limits (the command line's own files), the 32-bit index range
    max_count = (
        max(limits.max_vertices, 3 * limits.max_triangles) if limits is not None else 2**32 - 1
    )
    g = Gltf(doc, binary, resolver, source, max_count)
    if limits is not None:
        g.decode_budget = 48 * limits.max_vertices + 12 * limits.max_triangles
    max_vertices = limits.max_vertices if limits is not None else 2**32 - 1
    max_triangles = limits.max_triangles if limits is not None else 2**32 - 1
    warnings: list[str] = []
    used = doc.get("extensionsUsed", [])
    if isinstance(used, list):
        for name in used:
            if isinstance(name, str) and name not in SUPPORTED_EXTENSIONS:
                warnings.append(f"extension {name} is not honoured: ignored")
    meshes = g.items("meshes")
    for k in opts.morph_weights:
        if not 0 <= k < len(meshes):
            raise MeshError(
                f"the model has {len(meshes)} mesh(es); there is no mesh {k}",
                ("mesh", "morph_weights", str(k)),
            )
    pose = None
    if opts.animation is not None:
        pose = animation.sample(g, opts.animation[0], opts.animation[1], warnings)
    elif g.items("animations"):
        n = len(g.items("animations"))
        warnings.append(f"the model has {n} animation(s), drawn at rest; `animation` samples one")
    hier = Hierarchy(g, pose)
    mats = materials.read_materials(g, warnings)
    parts = _Parts(sorted(opts.material_slots))
    cameras: dict[int, FileCamera] = {}
    for node_i, node, world in hier.order():
        if "camera" in node and node["camera"] not in cameras:
            cameras[node["camera"]] = _file_camera(g, node["camera"], world)
        if "mesh" not in node:
            continue
        mesh_i = node["mesh"]
        mesh = g.item("meshes", mesh_i)
        mesh_loc = g.loc("meshes", mesh_i)
        joints = None
        if "skin" in node:
            joints = deform.joint_matrices(g, node["skin"], hier.world)
        inst = hier.instances(node_i, node, max_vertices)
        # a skinned mesh is placed by its joints alone: its node's transform is ignored
        # (glTF 2.0 section 3.7.3.3)
        base = np.eye(4) if joints is not None else world
        placements = [base] if inst is None else list(base @ inst)
        for p, prim in enumerate(as_array(mesh.get("primitives", []), (*mesh_loc, "primitives"))):
            where = (*mesh_loc, "primitives", p)
            prim = as_object(prim, where)
            mode = whole(prim.get("mode", 4), (*where, "mode"), hi=6)
            geo = _read_primitive(g, prim, where, max_vertices)
            pos, nor = geo.pos, geo.nor
            n = pos.shape[0]
            if parts.vertices + n * len(placements) > max_vertices:
                raise LimitError(("mesh",), f"has more than {max_vertices} vertices (the limit)")
            tris, segments, points = _elements(mode, geo.indices, where)
            if parts.triangles + tris.shape[0] * len(placements) > max_triangles:
                raise LimitError(("mesh",), f"has more than {max_triangles} triangles (the limit)")
            targets = as_array(prim.get("targets", []), (*where, "targets"))
            if targets:
                weights = deform.morph_weights(
                    len(targets),
                    mesh,
                    node,
                    pose.weights.get(node_i) if pose is not None else None,
                    opts.morph_weights.get(mesh_i),
                    where,
                    ("mesh", "morph_weights", str(mesh_i)),
                )
                pos, nor = deform.morph(g, targets, weights, pos, nor, where)
            mirrored_v = None
            if joints is not None:
                attrs = as_object(prim.get("attributes", {}), (*where, "attributes"))
                pos, nor, mirrored_v = deform.skin(g, attrs, joints, pos, nor, where)
            if mode < 4 and nor is None:
                # glTF gives points and lines no computed normals: without NORMAL they are
                # lit by the zero normal (semantics.md section 4: ambient, no diffuse)
                nor = np.zeros_like(pos)
            matcol = None
            if opts.material_colors:
                factor = materials.base_color_factor(g, prim, where)
                matcol = materials.material_colors(factor, geo.color0, n)
            material = prim.get("material")
            if material is not None:
                g.item("materials", material)  # named: it must exist
            matuv = {slot: _material_uv(g, prim, mats, slot, geo, where) for slot in parts.slots}
            for m in placements:
                parts.add(m, pos, nor, tris, mirrored_v, geo.extra, matcol, material, matuv)
                parts.add_elements(segments, points)
    if not parts.pos:
        raise MeshError("contains no primitives in its scene", ("mesh", source))
    placed = tuple(cameras.get(i) for i in range(len(g.items("cameras"))))
    return check_mesh(
        parts.mesh(
            images=g.images(),
            materials=mats,
            cameras=placed,
            warnings=tuple(warnings),
        ),
        limits,
    )


@dataclass
class _Geometry:
    pos: F64
    nor: F64 | None
    indices: NDArray[np.int64]
    extra: dict[str, Any]  # COLOR_n as 8-bit, TEXCOORD_n as floats; None where absent
    color0: F64 | None  # COLOR_0 as linear floats, for material colours


_DTYPE_SCALE = {np.dtype(dt): scale for dt, scale in COMPONENTS.values() if scale is not None}


def _read_primitive(g: Gltf, prim: dict[str, Any], where: Loc, max_vertices: int) -> _Geometry:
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
        g.charge(n, 48, dloc)
        g.charge(n_idx or 0, 4, dloc)
        view, _ = g.buffer_view(draco.get("bufferView"))
        dmesh, raw_indices = compression.decode_draco(
            bytes(view), points=n, indices=n_idx, loc=dloc
        )
        ids = as_object(draco.get("attributes", {}), (*dloc, "attributes"))
        for name, uid in ids.items():
            if name not in attrs:
                continue
            data = compression.draco_attribute(dmesh, uid, (*dloc, "attributes", name))
            acc = g.item("accessors", attrs[name])
            scale = _DTYPE_SCALE.get(data.dtype)
            values = data.astype(np.float64)
            if acc.get("normalized") and scale is not None:
                values = values / scale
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
            extra[name] = _colors(arr)
        else:
            extra[name] = arr
    nor = attribute("NORMAL") if "NORMAL" in attrs else None
    return _Geometry(pos, nor, raw_indices, extra, color0)


def _material_uv(
    g: Gltf,
    prim: dict[str, Any],
    mats: tuple[Material, ...],
    slot: str,
    geo: _Geometry,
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


class _Parts:
    """Placed primitives, concatenated in glTF order."""

    def __init__(self, slots: list[str]) -> None:
        self.slots = slots
        self.matuv: dict[str, list[Any]] = {k: [] for k in slots}
        self.lines: list[NDArray[np.int64]] = []
        self.points: list[NDArray[np.int64]] = []
        self.primitives: list[Primitive] = []
        self.pos: list[F64] = []
        self.nor: list[F64] = []
        self.idx: list[NDArray[np.int64]] = []
        self.extra: dict[str, list[Any]] = {k: [] for k in EXTRA}
        self.matcol: list[Any] = []
        self.vertices = 0
        self.triangles = 0

    def add(
        self,
        world: F64,
        pos: F64,
        nor: F64 | None,
        tris: NDArray[np.int64],
        mirrored_v: NDArray[np.bool_] | None,
        extra: dict[str, Any],
        matcol: Any,
        material: int | None,
        matuv: dict[str, F64 | None],
    ) -> None:
        with np.errstate(over="ignore", invalid="ignore"):
            # a huge scale overflows the determinant; check_coordinates refuses its vertices
            det = np.linalg.det(world[:3, :3])
            normal_m = (
                np.linalg.inv(world[:3, :3]).T
                if math.isfinite(det) and abs(det) > 1e-300
                else np.zeros((3, 3))
            )
            world_pos = pos @ world[:3, :3].T + world[:3, 3]
        check_coordinates(world_pos, self.vertices)  # before smooth normals square them
        # A mirroring transform (det < 0) turns every triangle's winding: swap two corners so
        # that front faces stay front (cull: back) and computed normals point outwards.
        flip = np.full(tris.shape[0], bool(det < 0))
        if mirrored_v is not None and tris.size:
            flip ^= mirrored_v[tris[:, 0]]
        if flip.any():
            tris = tris.copy()
            tris[flip] = tris[flip][:, [0, 2, 1]]
        if nor is not None:
            nor_w = normalize_rows(nor @ normal_m.T)
        else:
            nor_w = smooth_normals(world_pos, tris.astype(np.uint32))
        self.pos.append(world_pos)
        self.nor.append(nor_w)
        self.idx.append(tris + self.vertices)
        for name, parts in self.extra.items():
            parts.append(extra[name])
        self.matcol.append(matcol)
        for slot, uv in matuv.items():
            self.matuv[slot].append(uv)
        self.primitives.append(
            Primitive(self.vertices, pos.shape[0], self.triangles, tris.shape[0], material)
        )
        self.vertices += pos.shape[0]
        self.triangles += tris.shape[0]

    def add_elements(
        self, segments: NDArray[np.int64] | None, points: NDArray[np.int64] | None
    ) -> None:
        """The last added primitive's lines and points (it was added with no triangles)."""
        base = self.primitives[-1].first_vertex
        if segments is not None:
            self.lines.append(segments + base)
        if points is not None:
            self.points.append(points + base)

    def mesh(self, **kwargs: Any) -> Mesh:
        sizes = [p.shape[0] for p in self.pos]

        def join(parts: list[Any], width: int, fill: float, dtype: Any) -> Any:
            if all(x is None for x in parts):
                return None
            return np.concatenate(
                [
                    x if x is not None else np.full((s, width), fill, dtype=dtype)
                    for x, s in zip(parts, sizes, strict=True)
                ]
            ).astype(dtype)

        return Mesh(
            positions=np.concatenate(self.pos),
            normals=np.concatenate(self.nor),
            indices=np.concatenate(self.idx).astype(np.uint32),
            # absent colours: opaque white (semantics.md section 2)
            colors0=join(self.extra["COLOR_0"], 4, 255, np.uint8),
            colors1=join(self.extra["COLOR_1"], 4, 255, np.uint8),
            uv0=join(self.extra["TEXCOORD_0"], 2, 0.0, np.float64),
            uv1=join(self.extra["TEXCOORD_1"], 2, 0.0, np.float64),
            material_colors=join(self.matcol, 4, 255, np.uint8),
            primitives=tuple(self.primitives),
            lines=np.concatenate(self.lines).astype(np.uint32) if self.lines else None,
            points=np.concatenate(self.points).astype(np.uint32) if self.points else None,
            material_uv=tuple(
                (slot, join(uvs, 2, 0.0, np.float64)) for slot, uvs in self.matuv.items()
            ),
            **kwargs,
        )


def _file_camera(g: Gltf, index: Any, world: F64) -> FileCamera:
    cam = g.item("cameras", index)
    loc = g.loc("cameras", index)
    kind = cam.get("type")
    if kind not in ("perspective", "orthographic"):
        raise MeshError(f"type must be perspective or orthographic, not {kind!r}", (*loc, "type"))
    params = as_object(cam.get(kind, {}), (*loc, kind))

    def number(name: str, default: float | None, positive: bool = True) -> float | None:
        v = params.get(name, default)
        if v is None:
            return None
        if (
            isinstance(v, bool)
            or not isinstance(v, (int, float))
            or not math.isfinite(v)
            or (positive and v <= 0)
        ):
            raise MeshError("must be a positive finite number", (*loc, kind, name))
        return float(v)

    name = cam.get("name") if isinstance(cam.get("name"), str) else None
    if kind == "perspective":
        yfov = number("yfov", None)
        if yfov is None or yfov >= math.pi:
            raise MeshError("yfov must be given, below pi radians", (*loc, kind, "yfov"))
        return FileCamera(
            world,
            kind,
            yfov=yfov,
            aspect=number("aspectRatio", None),
            znear=number("znear", 0.01) or 0.01,
            zfar=number("zfar", None),
            name=name,
        )
    ymag = number("ymag", 1.0) or 1.0
    return FileCamera(
        world,
        kind,
        znear=number("znear", 0.01, positive=False) or 0.0,
        zfar=number("zfar", 100.0),
        ymag=abs(ymag),
        name=name,
    )


def from_glb(
    data: bytes,
    *,
    resolver: Resolver | None = None,
    limits: MeshLimits | None = None,
    source: str = "glb",
    options: GltfOptions | None = None,
) -> Mesh:
    doc, binary = parse_glb(data)
    return from_gltf(doc, binary, resolver=resolver, limits=limits, source=source, options=options)
