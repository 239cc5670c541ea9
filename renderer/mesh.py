"""Meshes: the renderer's one mesh type, its checks, and meshes from raw arrays.

glTF files are read by `renderer.gltf` (safe by construction: every URI in the model is checked
before any data is decoded), builtin shapes come from `renderer.builtins`. Vertex order is the glTF
order (semantics.md section 2): primitives in node-traversal order, concatenated, never merged.
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from renderer.errors import LimitError, MeshError

F64 = NDArray[np.float64]
MAX_COORD = 1e6  # semantics.md section 9


@dataclass(frozen=True)
class FileLight:
    """A light the model's file places (KHR_lights_punctual at a node), in world space."""

    kind: str  # "directional", "point" or "spot"
    color: tuple[float, float, float]
    intensity: float
    range: float | None
    inner: float  # radians
    outer: float
    position: tuple[float, float, float]
    direction: tuple[float, float, float]  # where it shines: the node's -Z, normalised
    name: str


@dataclass(frozen=True, eq=False)
class FileCamera:
    """A camera the model's file places (glTF `cameras` at a node): what `camera.gltf` uses."""

    world: F64  # 4x4, camera -> world (the node's world matrix)
    projection: str  # "perspective" or "orthographic"
    yfov: float = 0.8  # radians
    aspect: float | None = None
    znear: float = 0.01
    zfar: float | None = None
    ymag: float = 1.0
    name: str | None = None


@dataclass(frozen=True)
class MaterialTexture:
    """A glTF material's texture: its image, its sampler as toonlit's filter and wrap, and the
    texture coordinate set it reads (KHR_texture_transform is baked into material_uv)."""

    image: int  # index into Mesh.images
    tex_coord: int
    filter: Literal["nearest", "linear", ""]  # "": the sampler does not say
    wrap: Literal["clamp", "repeat", "mirror"]
    wrap_t: Literal["clamp", "repeat", "mirror"] | None = None  # where t wraps otherwise
    # the sampler's minFilter (a GL enum); glTF leaves it to the viewer where the file is
    # silent, and viewers take LINEAR_MIPMAP_LINEAR
    min_filter: int = 9987


@dataclass(frozen=True)
class Material:
    textures: tuple[tuple[str, MaterialTexture], ...] = ()  # by slot: baseColor, emissive
    alpha_mode: str = "OPAQUE"  # OPAQUE, MASK, BLEND
    alpha_cutoff: float = 0.5
    double_sided: bool = False

    def texture(self, slot: str) -> MaterialTexture | None:
        return dict(self.textures).get(slot)


DEFAULT_MATERIAL = Material()


@dataclass(frozen=True)
class Primitive:
    """One placed glTF primitive: a contiguous range of vertices and triangles."""

    first_vertex: int
    vertex_count: int
    first_triangle: int
    triangle_count: int
    material: int | None  # index into Mesh.materials; None: glTF's default material


@dataclass(frozen=True, eq=False)
class Mesh:
    positions: F64  # (N, 3), world space (node transforms applied)
    normals: F64  # (N, 3), world space, unit length or zero
    indices: NDArray[np.uint32]  # (T, 3)
    colors0: NDArray[np.uint8] | None = None  # (N, 4) RGBA8
    colors1: NDArray[np.uint8] | None = None
    uv0: F64 | None = None  # (N, 2)
    uv1: F64 | None = None
    images: tuple[bytes, ...] = ()  # embedded glTF images, in glTF order
    # glTF points and lines, drawn lit like the triangles (their vertices are in the arrays
    # above, in glTF order): (L, 2) line segments and (P,) points, by vertex index
    lines: NDArray[np.uint32] | None = None
    points: NDArray[np.uint32] | None = None
    # each vertex's glTF material colour: baseColorFactor x COLOR_0, sRGB-encoded to 8 bits
    # (material_source "gltf"); None for meshes without materials (builtins, arrays)
    material_colors: NDArray[np.uint8] | None = None
    materials: tuple[Material, ...] = ()  # the glTF materials, by index
    primitives: tuple[Primitive, ...] = ()  # glTF meshes: each placed primitive, in order
    # per material texture slot asked for: each vertex's texture coordinate for its primitive's
    # texture in that slot (TEXCOORD_n with KHR_texture_transform applied; 0 where none)
    material_uv: tuple[tuple[str, F64], ...] = ()
    cameras: tuple[FileCamera | None, ...] = ()  # by glTF camera index; None: no node places it
    lights: tuple[FileLight, ...] = ()  # KHR_lights_punctual, in the scene's node order
    warnings: tuple[str, ...] = ()  # what the loader ignored or decided
    clips: tuple[str, ...] = ()  # glTF animation names, by index ("clip<i>" for an unnamed one)
    # the world position of the animation's root node in this pose (animation.root_node; held
    # with in_place), None without one: a sheet's ground pivot lies under it
    root: tuple[float, float, float] | None = None

    @property
    def vertex_count(self) -> int:
        return int(self.positions.shape[0])

    @property
    def triangle_count(self) -> int:
        return int(self.indices.shape[0])

    def bounds(self) -> tuple[F64, F64]:
        """The box around the positions, found once a mesh (its arrays never change after
        loading; a cached builtin serves many requests). Column by column: numpy's reduction
        over axis 0 of an (N, 3) array took 33 ms for 655k vertices, this 9."""
        kept: tuple[F64, F64] | None = self.__dict__.get("_bounds")
        if kept is None:
            p = self.positions
            lo = np.array([p[:, k].min() for k in range(p.shape[1])])
            hi = np.array([p[:, k].max() for k in range(p.shape[1])])
            kept = (lo, hi)
            self.__dict__["_bounds"] = kept  # frozen dataclass: set beside its fields
        return kept


@dataclass(frozen=True)
class MeshLimits:
    max_vertices: int = 2_000_000
    max_triangles: int = 4_000_000
    # glTF work bounded before any traversal: a 16 MB file of a million empty nodes took over
    # 20 s to walk (2-core machine). Placing costs about 11 us and 1.4 KB a primitive (placed
    # in arrays): the 100,000 allowed take 1.1 s and 140 MB at most
    max_nodes: int = 50_000
    max_primitives: int = 100_000  # primitives placed: each mesh node's, times its instances
    max_accessors: int = 100_000
    deadline: float | None = None  # time.perf_counter() by which loading must end


# ------------------------------------------------------------------------------------ utilities

# float32 copies of read-only arrays (a cached builtin's positions and normals), kept while the
# array lives: a 1M-vertex mesh's conversion cost 7 ms an array a render
_FLOAT32: dict[int, tuple[weakref.ref[NDArray[Any]], NDArray[np.float32]]] = {}
_FLOAT32_LOCK = threading.Lock()


def as_float32(data: NDArray[Any]) -> NDArray[np.float32]:
    """`data` as packed float32 (beyond float32 is inf, as the GPU would take it). For a
    read-only array of 4096 values or more, the copy is made once and kept while the array
    lives (writable arrays may change, so they are converted each time)."""
    if data.dtype == np.float32 and data.flags.c_contiguous:
        return data
    # read-only: a cached builtin's arrays (their bases are the builder's, never exposed)
    cacheable = isinstance(data, np.ndarray) and not data.flags.writeable and data.size >= 4096
    if cacheable:
        with _FLOAT32_LOCK:
            kept = _FLOAT32.get(id(data))
            if kept is not None and kept[0]() is data:
                return kept[1]
    with np.errstate(over="ignore"):
        out = np.ascontiguousarray(data, dtype=np.float32)
    if cacheable:
        key = id(data)

        def forget(_: object) -> None:
            with _FLOAT32_LOCK:
                if key in _FLOAT32 and _FLOAT32[key][0]() is None:
                    del _FLOAT32[key]

        with _FLOAT32_LOCK:
            _FLOAT32[key] = (weakref.ref(data, forget), out)
    return out


def normalize_rows(v: F64) -> F64:
    """Unit rows; a row shorter than 1e-12 becomes 0 (the zero guard of semantics.md section 4).
    Scale-safe (section 4): a row whose squared length overflows (a normal of (0, 0, 1e200))
    is first divided by its largest absolute component, so every finite row normalises. Rows
    that do not overflow take the direct quotient, bit for bit what they always did."""
    with np.errstate(over="ignore"):
        sq = np.einsum("ij,ij->i", v, v)
    ok = sq >= 1e-24
    out = np.zeros_like(v)
    big = np.isinf(sq)
    ok &= ~big
    out[ok] = v[ok] / np.sqrt(sq[ok])[:, None]
    if big.any():
        m = np.max(np.abs(v[big]), axis=1)
        w = v[big] / m[:, None]
        out[big] = w / np.sqrt(np.einsum("ij,ij->i", w, w))[:, None]
    return out


def weld(
    positions: F64, groups: NDArray[np.int64] | None = None
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Vertices at the same position, as np.unique(positions, axis=0) groups them: the first
    vertex of each distinct position and each vertex's group. Rows are compared as 24-byte
    strings (one sort of N keys instead of numpy's row-wise unique), -0.0 made 0.0 first so
    that the bytes agree where the numbers do. With `groups` (a number a vertex), vertices
    weld only within their group: many placed primitives are welded in one sort."""
    pos = np.ascontiguousarray(positions, np.float64) + 0.0
    if groups is not None:
        keyed = np.empty((pos.shape[0], 4))
        keyed[:, 0] = np.asarray(groups, dtype=np.int64).view(np.float64)  # its bytes only
        keyed[:, 1:] = pos
        pos = keyed
    rows = pos.view(np.dtype((np.void, pos.dtype.itemsize * pos.shape[1]))).ravel()
    _, first, group = np.unique(rows, return_index=True, return_inverse=True)
    return first, group.reshape(-1)


def smooth_normals(
    positions: F64, indices: NDArray[np.uint32], groups: NDArray[np.int64] | None = None
) -> F64:
    """Area-weighted face normals summed over every vertex at the same position, so split
    vertices (seams, unindexed triangles) still get one smooth normal. Order is unchanged.
    `groups` (see weld) keeps placed primitives apart: each vertex gets, bit for bit, what
    its own group alone would give it (its faces are summed in the same order)."""
    _, key = weld(positions, groups)
    tri = positions[indices]
    face = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    acc = np.zeros((int(key.max()) + 1 if key.size else 0, 3))
    for c in range(3):
        np.add.at(acc, key[indices[:, c]], face)
    return normalize_rows(acc[key])


def check_mesh(mesh: Mesh, limits: MeshLimits | None) -> Mesh:
    check_counts(mesh, limits)
    check_coordinates(mesh.positions)
    return mesh


def check_counts(mesh: Mesh, limits: MeshLimits | None) -> None:
    """The mesh's vertices and triangles within the limits, and something to draw."""
    if limits is not None:
        if mesh.vertex_count > limits.max_vertices:
            raise LimitError(
                ("mesh",),
                f"has {mesh.vertex_count} vertices; the limit is {limits.max_vertices}",
            )
        if mesh.triangle_count > limits.max_triangles:
            raise LimitError(
                ("mesh",),
                f"has {mesh.triangle_count} triangles; the limit is {limits.max_triangles}",
            )
    drawn = mesh.triangle_count + sum(
        int(a.shape[0]) for a in (mesh.lines, mesh.points) if a is not None
    )
    if mesh.vertex_count == 0 or drawn == 0:
        raise MeshError("has no triangles")


def check_coordinates(positions: F64, first: int = 0) -> None:
    """Every coordinate within MAX_COORD; not finite counts as beyond it (a glTF node matrix
    can carry NaN, which Python's JSON reader accepts). `first` numbers the vertices. One flat
    reduction when all is well: a per-row max took 82 ms for 2M vertices, this 10 ms."""
    within = np.abs(positions) <= MAX_COORD  # NaN compares false
    if not within.all():
        k = int(np.argmin(within.all(axis=1)))
        raise MeshError(
            f"vertex {first + k} lies at {positions[k].tolist()} after transforms, beyond the "
            f"bound {MAX_COORD:g}"
        )


# --------------------------------------------------------------------------------------- arrays


def from_arrays(
    positions: Any,
    normals: Any = None,
    colors: Any = None,
    uvs: Any = None,
    indices: Any = None,
    limits: MeshLimits | None = None,
) -> Mesh:
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    n = pos.shape[0]
    if indices is None:
        idx = np.arange(n, dtype=np.uint32).reshape(-1, 3)
    else:
        idx = np.asarray(indices, dtype=np.uint32).reshape(-1, 3)
    nor = (
        normalize_rows(np.asarray(normals, dtype=np.float64).reshape(-1, 3))
        if normals is not None
        else smooth_normals(pos, idx)
    )
    col = None if colors is None else np.asarray(colors, dtype=np.uint8).reshape(-1, 4)
    uv = None if uvs is None else np.asarray(uvs, dtype=np.float64).reshape(-1, 2)
    return check_mesh(Mesh(pos, nor, idx, colors0=col, uv0=uv), limits)
