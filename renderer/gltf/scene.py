"""glTF 2.0 documents to a Mesh: primitives in node-traversal order, concatenated, never merged
(semantics.md section 2)."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer import budget
from renderer.errors import LimitError, MeshError
from renderer.gltf import animation, cameras, deform, lights, materials, primitives
from renderer.gltf.container import (
    SUPPORTED_EXTENSIONS,
    Gltf,
    Resolver,
    as_array,
    as_object,
    is_index,
    parse_glb,
    whole,
)
from renderer.gltf.nodes import Hierarchy
from renderer.gltf.primitives import EXTRA
from renderer.mesh import (
    F64,
    FileCamera,
    FileLight,
    Mesh,
    MeshLimits,
    Primitive,
    check_coordinates,
    check_mesh,
    normalize_rows,
    smooth_normals,
)


@dataclass(frozen=True)
class GltfOptions:
    """What a scene asks of the loader: morph weights by mesh index (overriding the file's),
    one animation sample (index, seconds), and whether to build material colours."""

    morph_weights: Mapping[int, tuple[float, ...]] = field(default_factory=dict)
    animation: tuple[int, float] | None = None
    # animation.in_place: the root's horizontal translation held at its value at this time
    hold_root_at: float | None = None
    material_colors: bool = False
    material_slots: frozenset[str] = frozenset()  # material textures asked for: their uvs
    scene: int | None = None  # mesh.scene: which of the file's scenes (None: the file's own)


def from_gltf(
    doc: dict[str, Any],
    binary: bytes | None = None,
    *,
    resolver: Resolver | None = None,
    limits: MeshLimits | None = None,
    source: str = "gltf",
    options: GltfOptions | None = None,
) -> Mesh:
    g = open_gltf(doc, binary, resolver=resolver, limits=limits, source=source)
    return place(g, limits, options or GltfOptions())


def open_gltf(
    doc: dict[str, Any],
    binary: bytes | None = None,
    *,
    resolver: Resolver | None = None,
    limits: MeshLimits | None = None,
    source: str = "gltf",
) -> Gltf:
    """The document's buffers, views and accessors, checked (container.Gltf)."""
    if not isinstance(doc, dict):
        raise MeshError("glTF must be a JSON object", ("mesh", source))
    # no accessor can be longer than a mesh within the limits needs (its indices); without
    # limits (the command line's own files), the 32-bit index range
    max_count = (
        max(limits.max_vertices, 3 * limits.max_triangles) if limits is not None else 2**32 - 1
    )
    # what the largest mesh within the limits holds uncompressed: 48 bytes a vertex
    # (positions, normals, uvs, colours) and 12 a triangle
    decode_limit = (
        48 * limits.max_vertices + 12 * limits.max_triangles if limits is not None else None
    )
    return Gltf(doc, binary, resolver, source, max_count, decode_limit)


def poses(
    g: Gltf,
    limits: MeshLimits | None,
    options: GltfOptions,
    times: list[float] | None = None,
    frames: int | None = None,
) -> tuple[list[Mesh], list[float]]:
    """The model placed at several times of animation `options.animation[0]`: the given
    `times`, or `frames` samples evenly over the clip with its end left out (so that a loop
    loops). The file is read once: its accessors and compressed data are decoded once and
    kept for every pose (Gltf.memo); only the placing is done again. Returns the meshes and
    the times sampled."""
    index = options.animation[0] if options.animation is not None else 0
    g.memo = {}
    if frames is not None:
        start, end = animation.time_range(g, index)
        times = [start + (end - start) * k / frames for k in range(frames)]
    assert times is not None
    if options.hold_root_at is not None:
        options = replace(options, hold_root_at=times[0])
    meshes = []
    for t in times:
        budget.current().check_time("posing the model")
        meshes.append(place(g, limits, replace(options, animation=(index, t))))
    return meshes, times


def place(g: Gltf, limits: MeshLimits | None, opts: GltfOptions) -> Mesh:
    """The document's default scene, placed and concatenated, posed as `opts` says."""
    doc, source = g.doc, g.source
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
        if opts.hold_root_at is not None:
            start = animation.sample(g, opts.animation[0], opts.hold_root_at, [])
            animation.hold_root(g, pose, start, warnings)
    elif g.items("animations"):
        n = len(g.items("animations"))
        warnings.append(f"the model has {n} animation(s), drawn at rest; `animation` samples one")
    hier = Hierarchy(g, pose, opts.scene)
    deadline = limits.deadline if limits is not None else None
    if limits is not None:
        check_work(g, limits)
    mats = materials.read_materials(g, warnings)
    parts = _Parts(sorted(opts.material_slots))
    at_nodes: dict[int, FileCamera] = {}
    file_lights: list[FileLight] = []
    read: dict[tuple[Any, int], primitives.Geometry] = {}
    for visited, (node_i, node, world) in enumerate(hier.order()):
        if deadline is not None and visited % 256 == 0 and time.perf_counter() > deadline:
            # past the request's deadline nobody waits for this: free the thread
            raise TimeoutError("loading the model passed the render timeout")
        if "camera" in node and node["camera"] not in at_nodes:
            at_nodes[node["camera"]] = cameras.file_camera(g, node["camera"], world)
        node_ext = node.get("extensions")
        if isinstance(node_ext, dict) and isinstance(node_ext.get(lights.EXTENSION), dict):
            index = node_ext[lights.EXTENSION].get("light")
            file_lights.append(lights.file_light(g, index, world, g.loc("nodes", node_i)))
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
            if deadline is not None and p % 64 == 63 and time.perf_counter() > deadline:
                raise TimeoutError("loading the model passed the render timeout")
            mode = whole(prim.get("mode", 4), (*where, "mode"), hi=6)
            # a mesh placed at many nodes is read once (its geometry does not depend on the
            # node; morphs and skins make new arrays from it)
            geo = read.get((mesh_i, p))
            if geo is None:
                geo = read[(mesh_i, p)] = primitives.read_primitive(g, prim, where, max_vertices)
            pos, nor = geo.pos, geo.nor
            n = pos.shape[0]
            if parts.vertices + n * len(placements) > max_vertices:
                raise LimitError(("mesh",), f"has more than {max_vertices} vertices (the limit)")
            tris, segments, points = primitives.elements(mode, geo.indices, where)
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
                pos, nor, mirrored_v = deform.skin(g, attrs, joints, pos, nor, where, warnings)
            if mode < 4 and nor is None:
                # glTF gives points and lines no computed normals: without NORMAL they are
                # lit by the zero normal (semantics.md section 4: ambient, no diffuse)
                nor = np.zeros_like(pos)
            matcol = None
            if opts.material_colors:
                factor = materials.base_color_factor(g, prim, where)
                matcol = materials.material_colors(factor, geo.color0, n)
                if "material" not in prim or mats[prim["material"]].alpha_mode == "OPAQUE":
                    # glTF 2.0 section 3.9.4: OPAQUE ignores alpha (the factor's and COLOR_0's)
                    matcol[:, 3] = 255
            material = prim.get("material")
            if material is not None:
                g.item("materials", material)  # named: it must exist
            matuv = {
                slot: primitives.material_uv(g, prim, mats, slot, geo, where)
                for slot in parts.slots
            }
            for m in placements:
                parts.add(m, pos, nor, tris, mirrored_v, geo.extra, matcol, material, matuv)
                parts.add_elements(segments, points)
    if not parts.pos:
        raise MeshError("contains no primitives in its scene", ("mesh", source))
    placed = tuple(at_nodes.get(i) for i in range(len(g.items("cameras"))))
    return check_mesh(
        parts.mesh(
            images=g.images(),
            materials=mats,
            cameras=placed,
            lights=tuple(file_lights),
            warnings=tuple(warnings),
        ),
        limits,
    )


def check_work(g: Gltf, limits: MeshLimits) -> None:
    """Bounds on the traversal, from counts alone, before any of it: the nodes, and the
    primitives that would be placed (each mesh node's primitives, times its instances)."""
    from renderer.gltf.nodes import INSTANCING

    nodes = g.items("nodes")
    for kind, limit, setting in (
        ("nodes", limits.max_nodes, "TOONLIT_MAX_GLTF_NODES"),
        ("accessors", limits.max_accessors, "TOONLIT_MAX_GLTF_ACCESSORS"),
    ):
        count = len(g.items(kind))
        if count > limit:
            raise LimitError(
                ("mesh",), f"has {count:,} glTF {kind}; the limit is {limit:,} ({setting})"
            )
    meshes = g.items("meshes")
    accessors = g.items("accessors")
    placed = 0
    for node in nodes:
        if not isinstance(node, dict) or not is_index(node.get("mesh"), len(meshes)):
            continue  # a broken reference is named where the traversal meets it
        mesh = meshes[node["mesh"]]
        prims = mesh.get("primitives") if isinstance(mesh, dict) else None
        copies = 1
        ext = node.get("extensions")
        inst = ext.get(INSTANCING) if isinstance(ext, dict) else None
        attrs = inst.get("attributes") if isinstance(inst, dict) else None
        if isinstance(attrs, dict) and attrs:
            counts = [
                accessors[a].get("count", 0)
                for a in attrs.values()
                if is_index(a, len(accessors)) and isinstance(accessors[a], dict)
            ]
            copies = max((c for c in counts if isinstance(c, int)), default=1)
        placed += (len(prims) if isinstance(prims, list) else 0) * max(copies, 1)
        if placed > limits.max_primitives:
            raise LimitError(
                ("mesh",),
                f"places more than {limits.max_primitives:,} primitives (each mesh node's "
                "primitives, times its instances); the limit is TOONLIT_MAX_GLTF_PRIMITIVES",
            )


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
        self._linear: dict[bytes, tuple[float, F64]] = {}
        self._normals: dict[tuple[int, bytes], F64] = {}
        self._kept: list[F64] = []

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
        linear = world[:3, :3]
        lkey = linear.tobytes()
        known = self._linear.get(lkey)
        with np.errstate(over="ignore", invalid="ignore"):
            if known is None:
                # a huge scale overflows the determinant; check_coordinates refuses its vertices
                d = float(np.linalg.det(linear))
                inv: F64 = np.asarray(
                    np.linalg.inv(linear).T
                    if math.isfinite(d) and abs(d) > 1e-300
                    else np.zeros((3, 3)),
                    dtype=np.float64,
                )
                # nodes that only translate share one linear part: computed once, the same
                # values bit for bit
                known = (d, inv)
                self._linear[lkey] = known
            det, normal_m = known
            world_pos = pos @ linear.T + world[:3, 3]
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
            nkey = (id(nor), lkey)
            nor_w = self._normals.get(nkey)
            if nor_w is None:
                nor_w = self._normals[nkey] = normalize_rows(nor @ normal_m.T)
                self._kept.append(nor)  # keeps id(nor) from being reused while it is a key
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
