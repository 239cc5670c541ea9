"""glTF 2.0 documents to a Mesh: primitives in node-traversal order, concatenated, never merged
(semantics.md section 2)."""

from __future__ import annotations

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
    clip_name: str | None = None  # animation.name: the clip by name (resolve_clip), not index
    # animation.clips with in_place: every clip's root held where the first clip's is, at
    # that clip's first time (clip index, seconds), so that all stand on one ground pivot
    hold_clip: tuple[int, float] | None = None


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
    options = resolve_clip(g, options)
    index = options.animation[0] if options.animation is not None else 0
    g.memo = {}
    if frames is not None:
        start, end = animation.time_range(g, index)
        times = [start + (end - start) * k / frames for k in range(frames)]
    assert times is not None
    if options.hold_root_at is not None and options.hold_clip is None:
        options = replace(options, hold_root_at=times[0])
    meshes: list[Mesh] = []
    spent = budget.current()
    own = 0  # what the last pose held of its own: the next one is charged as much first
    for k, t in enumerate(times):
        spent.check_time("posing the model")
        if own:
            spent.charge(own, ("animation",), f"pose {k} of {len(times)}")
        pose = place(g, limits, replace(options, animation=(index, t)))
        if meshes:
            pose, held = _share(meshes[0], pose)
        else:
            held = sum(a.nbytes for a in _arrays(pose).values())
        if held > own:  # a pose may hold more than the one before (a morph, a skin)
            spent.charge(held - own, ("animation",), f"pose {k} of {len(times)}")
        own = held
        meshes.append(pose)
    return meshes, times


def _arrays(mesh: Mesh) -> dict[str, NDArray[Any]]:
    return {name: value for name, value in vars(mesh).items() if isinstance(value, np.ndarray)}


def _share(rest: Mesh, pose: Mesh) -> tuple[Mesh, int]:
    """The pose with every array that equals the first pose's replaced by that one (indices,
    colours, texture coordinates rarely move), and the bytes of the arrays it keeps of its own:
    64 poses of one clip hold 64 positions and normals, not 64 copies of everything."""
    first = _arrays(rest)
    same: dict[str, Any] = {}
    held = 0
    for name, a in _arrays(pose).items():
        b = first.get(name)
        if b is not None and a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b):
            same[name] = b
        else:
            held += a.nbytes
    uv = tuple(
        (slot, dict(rest.material_uv).get(slot, a))
        if np.array_equal(dict(rest.material_uv).get(slot, np.empty(0)), a)
        else (slot, a)
        for slot, a in pose.material_uv
    )
    return replace(pose, **same, material_uv=uv), held


def place(g: Gltf, limits: MeshLimits | None, opts: GltfOptions) -> Mesh:
    """The document's default scene, placed and concatenated, posed as `opts` says."""
    opts = resolve_clip(g, opts)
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
            clip, at = opts.hold_clip or (opts.animation[0], opts.hold_root_at)
            start = animation.sample(g, clip, at, [])
            animation.hold_root(g, pose, start, warnings)
    elif g.items("animations"):
        n = len(g.items("animations"))
        warnings.append(f"the model has {n} animation(s), drawn at rest; `animation` samples one")
    hier = Hierarchy(g, pose, opts.scene)
    deadline = limits.deadline if limits is not None else None
    if limits is not None:
        check_work(g, limits)
    mats = materials.read_materials(g, warnings)
    parts = _Parts(sorted(opts.material_slots), max_vertices, max_triangles)
    at_nodes: dict[int, FileCamera] = {}
    file_lights: list[FileLight] = []
    read: dict[tuple[Any, int], primitives.Geometry] = {}
    # what an unmorphed primitive of an unskinned node draws does not depend on the node:
    # made once, placed at every node that names its mesh
    shared: dict[tuple[Any, int], _Variant] = {}
    order, worlds = hier.walk()
    nodes = g.items("nodes")
    known: dict[Any, dict[str, Any]] = {}  # meshes by index, each checked once
    for visited, node_i in enumerate(order):
        if deadline is not None and visited % 256 == 0 and time.perf_counter() > deadline:
            # past the request's deadline nobody waits for this: free the thread
            raise TimeoutError("loading the model passed the render timeout")
        node = nodes[node_i]
        if "camera" in node and node["camera"] not in at_nodes:
            at_nodes[node["camera"]] = cameras.file_camera(g, node["camera"], worlds[visited])
        node_ext = node.get("extensions")
        if isinstance(node_ext, dict) and isinstance(node_ext.get(lights.EXTENSION), dict):
            index = node_ext[lights.EXTENSION].get("light")
            file_lights.append(lights.file_light(g, index, worlds[visited], g.loc("nodes", node_i)))
        if "mesh" not in node:
            continue
        mesh_i = node["mesh"]
        mesh = known.get(mesh_i) if type(mesh_i) is int else None
        if mesh is None:
            mesh = known[mesh_i] = g.item("meshes", mesh_i)
        mesh_loc = g.loc("meshes", mesh_i)
        joints = None
        if "skin" in node:
            joints = deform.joint_matrices(g, node["skin"], hier.world)
        inst = hier.instances(node_i, node, max_vertices) if node_ext is not None else None
        # a skinned mesh is placed by its joints alone: its node's transform is ignored
        # (glTF 2.0 section 3.7.3.3)
        base = np.eye(4) if joints is not None else worlds[visited]
        placements = [base] if inst is None else list(base @ inst)
        for p, prim in enumerate(as_array(mesh.get("primitives", []), (*mesh_loc, "primitives"))):
            if deadline is not None and p % 64 == 63 and time.perf_counter() > deadline:
                raise TimeoutError("loading the model passed the render timeout")
            variant = shared.get((mesh_i, p)) if joints is None else None
            if variant is None:
                where = (*mesh_loc, "primitives", p)
                prim = as_object(prim, where)
                mode = whole(prim.get("mode", 4), (*where, "mode"), hi=6)
                # a mesh placed at many nodes is read once (morphs and skins make new arrays)
                geo = read.get((mesh_i, p))
                if geo is None:
                    geo = read[(mesh_i, p)] = primitives.read_primitive(
                        g, prim, where, max_vertices
                    )
                tris, segments, points = primitives.elements(mode, geo.indices, where)
                # the limits before any morph or skin works on the vertices
                parts.room(geo.pos.shape[0], tris.shape[0], len(placements))
                variant = _Variant(geo.pos, geo.nor, tris, segments, points)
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
                    variant.pos, variant.nor = deform.morph(
                        g, targets, weights, variant.pos, variant.nor, where
                    )
                if joints is not None:
                    attrs = as_object(prim.get("attributes", {}), (*where, "attributes"))
                    variant.pos, variant.nor, variant.mirrored_v = deform.skin(
                        g, attrs, joints, variant.pos, variant.nor, where, warnings
                    )
                if mode < 4 and variant.nor is None:
                    # glTF gives points and lines no computed normals: without NORMAL they are
                    # lit by the zero normal (semantics.md section 4: ambient, no diffuse)
                    variant.nor = np.zeros_like(variant.pos)
                _dress(variant, g, prim, where, geo, mats, opts, parts.slots)
                if joints is None and not targets:
                    shared[(mesh_i, p)] = variant
            else:
                parts.room(variant.pos.shape[0], variant.tris.shape[0], len(placements))
            for m in placements:
                parts.add(m, variant)
    if not parts.primitives:
        raise MeshError("contains no primitives in its scene", ("mesh", source))
    placed = tuple(at_nodes.get(i) for i in range(len(g.items("cameras"))))
    root_at = None
    if pose is not None:
        r = animation.root_node(g, pose)
        if r is not None:
            w = hier.world(r, g.loc("nodes", r))
            root_at = (float(w[0, 3]), float(w[1, 3]), float(w[2, 3]))
    return check_mesh(
        parts.mesh(
            images=g.images(),
            materials=mats,
            cameras=placed,
            lights=tuple(file_lights),
            warnings=tuple(warnings),
            clips=clip_names(g),
            root=root_at,
        ),
        limits,
    )


def resolve_clip(g: Gltf, opts: GltfOptions) -> GltfOptions:
    """The options with `animation.name` turned into the clip's index; a name the model lacks
    is a 422 that lists the model's clips."""
    if opts.clip_name is None:
        return opts
    names = clip_names(g)
    if opts.clip_name not in names:
        listed = ", ".join(repr(n) for n in names[:50]) or "none"
        raise MeshError(
            f"the model has no clip {opts.clip_name!r}; its clips: {listed}", ("animation", "name")
        )
    time = opts.animation[1] if opts.animation is not None else 0.0
    return replace(opts, animation=(names.index(opts.clip_name), time), clip_name=None)


def clip_names(g: Gltf) -> tuple[str, ...]:
    """Each animation's name, as sheets tag their frames (`<clip>_<direction>`): its glTF name,
    else clip<i>."""
    names = []
    for i, anim in enumerate(g.items("animations")):
        name = anim.get("name") if isinstance(anim, dict) else None
        names.append(name.strip() if isinstance(name, str) and name.strip() else f"clip{i}")
    return tuple(names)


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
    # primitives a mesh has (a broken reference is named where the traversal meets it)
    prims = [
        len(m["primitives"]) if isinstance(m, dict) and isinstance(m.get("primitives"), list) else 0
        for m in meshes
    ]
    placed = 0
    for node in nodes:
        if type(node) is not dict:
            continue
        mesh = node.get("mesh")
        if type(mesh) is not int or not 0 <= mesh < len(prims):
            continue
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
        placed += prims[mesh] * max(copies, 1)
        if placed > limits.max_primitives:
            raise LimitError(
                ("mesh",),
                f"places more than {limits.max_primitives:,} primitives (each mesh node's "
                "primitives, times its instances); the limit is TOONLIT_MAX_GLTF_PRIMITIVES",
            )


@dataclass(eq=False)
class _Variant:
    """What one placed primitive draws, in its mesh's own space, before any node's transform:
    one for every placement of an unmorphed primitive of unskinned nodes, one a node
    otherwise."""

    pos: F64
    nor: F64 | None
    tris: NDArray[np.int64]
    segments: NDArray[np.int64] | None
    points: NDArray[np.int64] | None
    mirrored_v: NDArray[np.bool_] | None = None  # skinned vertices whose joints mirror
    extra: dict[str, Any] = field(default_factory=dict)
    matcol: Any = None
    material: int | None = None
    matuv: dict[str, F64 | None] = field(default_factory=dict)
    number: int = -1  # its place in _Parts.variants


def _dress(
    v: _Variant,
    g: Gltf,
    prim: dict[str, Any],
    where: tuple[Any, ...],
    geo: primitives.Geometry,
    mats: tuple[Any, ...],
    opts: GltfOptions,
    slots: list[str],
) -> None:
    """The variant's colours, material and material uvs, which no node changes."""
    v.extra = geo.extra
    if opts.material_colors:
        factor = materials.base_color_factor(g, prim, where)
        v.matcol = materials.material_colors(factor, geo.color0, v.pos.shape[0])
        if "material" not in prim or mats[prim["material"]].alpha_mode == "OPAQUE":
            # glTF 2.0 section 3.9.4: OPAQUE ignores alpha (the factor's and COLOR_0's)
            v.matcol[:, 3] = 255
    v.material = prim.get("material")
    if v.material is not None:
        g.item("materials", v.material)  # named: it must exist
    v.matuv = {slot: primitives.material_uv(g, prim, mats, slot, geo, where) for slot in slots}


class _Parts:
    """Placed primitives in glTF order: a record a placement while the nodes are walked, and
    the world-space arrays made at the end, a variant at a time with stacked array
    operations (the same arithmetic, bit for bit, as placing each record alone)."""

    def __init__(self, slots: list[str], max_vertices: int, max_triangles: int) -> None:
        self.slots = slots
        self.max_vertices, self.max_triangles = max_vertices, max_triangles
        self.variants: list[_Variant] = []
        self.placed: list[int] = []  # each record's variant
        self.matrices: list[F64] = []  # each record's world matrix
        self.primitives: list[Primitive] = []
        self.lines: list[NDArray[np.int64]] = []
        self.points: list[NDArray[np.int64]] = []
        self.vertices = 0
        self.triangles = 0

    def room(self, n: int, t: int, copies: int) -> None:
        """Refuses `copies` placements of n vertices and t triangles beyond the limits."""
        if self.vertices + n * copies > self.max_vertices:
            raise LimitError(("mesh",), f"has more than {self.max_vertices} vertices (the limit)")
        if self.triangles + t * copies > self.max_triangles:
            raise LimitError(("mesh",), f"has more than {self.max_triangles} triangles (the limit)")

    def add(self, world: F64, v: _Variant) -> None:
        if v.number < 0:
            v.number = len(self.variants)
            self.variants.append(v)
        n, t = v.pos.shape[0], v.tris.shape[0]
        base = self.vertices
        self.placed.append(v.number)
        self.matrices.append(world)
        self.primitives.append(Primitive(base, n, self.triangles, t, v.material))
        if v.segments is not None:
            self.lines.append(v.segments + base)
        if v.points is not None:
            self.points.append(v.points + base)
        self.vertices += n
        self.triangles += t

    def mesh(self, **kwargs: Any) -> Mesh:
        records = len(self.placed)
        world = np.stack(self.matrices)
        first_v = np.fromiter((p.first_vertex for p in self.primitives), np.int64, records)
        first_t = np.fromiter((p.first_triangle for p in self.primitives), np.int64, records)
        # records sharing a linear part share its determinant and normal matrix
        linear = np.ascontiguousarray(world[:, :3, :3]).reshape(records, 9)
        keys = linear.view(np.dtype((np.void, 72))).ravel()
        _, first_of, which = np.unique(keys, return_index=True, return_inverse=True)
        dets, inverses = _normal_matrices(world[first_of, :3, :3])
        placed = np.asarray(self.placed, dtype=np.int64)
        by_variant = np.argsort(placed, kind="stable")
        bounds = np.searchsorted(placed[by_variant], np.arange(len(self.variants) + 1))
        groups = [by_variant[bounds[k] : bounds[k + 1]] for k in range(len(self.variants))]
        pos = np.empty((self.vertices, 3))
        for v, js in zip(self.variants, groups, strict=True):
            with np.errstate(over="ignore", invalid="ignore"):
                wp = np.matmul(v.pos[None], world[js, :3, :3].transpose(0, 2, 1))
                wp += world[js, None, :3, 3]
            pos[_rows(first_v[js], v.pos.shape[0])] = wp.reshape(-1, 3)
        check_coordinates(pos)  # before smooth normals square them
        nor = np.empty((self.vertices, 3))
        idx = np.empty((self.triangles, 3), dtype=np.int64)
        for v, js in zip(self.variants, groups, strict=True):
            n = v.pos.shape[0]
            # A mirroring transform (det < 0) turns every triangle's winding: swap two corners
            # so that front faces stay front (cull: back) and computed normals point outwards.
            mirrors = dets[which[js]] < 0
            if v.mirrored_v is None:
                sets = [(js[~mirrors], False), (js[mirrors], True)]
            else:  # skinned: a triangle turns where its joints mirror too, record by record
                sets = [(js[k : k + 1], bool(mirrors[k])) for k in range(len(js))]
            for sel, mirrored in sets:
                if not sel.size:
                    continue
                tris = v.tris
                flip = np.full(tris.shape[0], mirrored)
                if v.mirrored_v is not None and tris.size:
                    flip ^= v.mirrored_v[tris[:, 0]]
                if flip.any():
                    tris = tris.copy()
                    tris[flip] = tris[flip][:, [0, 2, 1]]
                if tris.size:
                    at = _rows(first_t[sel], tris.shape[0])
                    idx[at] = (tris[None] + first_v[sel][:, None, None]).reshape(-1, 3)
                rows = _rows(first_v[sel], n)
                if v.nor is not None:
                    # one set of normals a distinct linear part, gathered to its records
                    linears, of = np.unique(which[sel], return_inverse=True)
                    with np.errstate(over="ignore", invalid="ignore"):
                        turned = np.matmul(v.nor[None], inverses[linears])
                        unit = normalize_rows(turned.reshape(-1, 3)).reshape(-1, n, 3)
                    nor[rows] = unit[of.reshape(-1)].reshape(-1, 3)
                else:
                    # each record welded alone, all in one sort (smooth_normals' groups)
                    local = (tris[None] + (np.arange(len(sel)) * n)[:, None, None]).reshape(-1, 3)
                    nor[rows] = smooth_normals(
                        pos[rows], local.astype(np.uint32), np.repeat(np.arange(len(sel)), n)
                    )

        def join(pick: Any, width: int, fill: float, dtype: Any) -> Any:
            values = [pick(v) for v in self.variants]
            if all(x is None for x in values):
                return None
            out = np.full((self.vertices, width), fill, dtype=dtype)
            for x, v, js in zip(values, self.variants, groups, strict=True):
                if x is not None:
                    n = v.pos.shape[0]
                    out[_rows(first_v[js], n)] = np.broadcast_to(x, (len(js), n, width)).reshape(
                        -1, width
                    )
            return out

        return Mesh(
            positions=pos,
            normals=nor,
            indices=idx.astype(np.uint32),
            # absent colours: opaque white (semantics.md section 2)
            colors0=join(lambda v: v.extra["COLOR_0"], 4, 255, np.uint8),
            colors1=join(lambda v: v.extra["COLOR_1"], 4, 255, np.uint8),
            uv0=join(lambda v: v.extra["TEXCOORD_0"], 2, 0.0, np.float64),
            uv1=join(lambda v: v.extra["TEXCOORD_1"], 2, 0.0, np.float64),
            material_colors=join(lambda v: v.matcol, 4, 255, np.uint8),
            primitives=tuple(self.primitives),
            lines=np.concatenate(self.lines).astype(np.uint32) if self.lines else None,
            points=np.concatenate(self.points).astype(np.uint32) if self.points else None,
            material_uv=tuple(
                (slot, join(lambda v, s=slot: v.matuv[s], 2, 0.0, np.float64))
                for slot in self.slots
            ),
            **kwargs,
        )


def _normal_matrices(linear: F64) -> tuple[F64, F64]:
    """The determinants (U,) and inverses (U, 3, 3) of node linear parts: normals are placed
    by the inverse transpose (n @ inverse). A huge scale overflows the determinant, and a
    singular or overflowing part places normals at zero (check_coordinates refuses the
    vertices of the first). Stacked, numpy runs the same LAPACK call on each matrix as it would
    alone, so the values are those of placing one at a time."""
    with np.errstate(over="ignore", invalid="ignore"):
        dets = np.linalg.det(linear)
    ok = np.isfinite(dets) & (np.abs(dets) > 1e-300)
    inverses = np.zeros_like(linear)
    if ok.any():
        inverses[ok] = np.linalg.inv(linear[ok])
    return dets, inverses


def _rows(first: NDArray[np.int64], n: int) -> NDArray[np.int64]:
    """The rows of records starting at `first`, n rows each, in record order."""
    return (first[:, None] + np.arange(n)).ravel()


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
