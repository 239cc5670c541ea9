"""Meshes: glTF 2.0 (GLB or JSON with embedded data), raw arrays and builtin shapes.

Loading is safe by construction: every URI in the model is checked before any data is decoded,
and only `data:` URIs are read, unless the caller passes a `resolver` (the command line's
`mesh.file` form, which may read the model's own relative files). Vertex order is the glTF order
(semantics.md section 2): primitives in node-traversal order, concatenated, never merged.
"""

from __future__ import annotations

import base64
import binascii
import functools
import json
import math
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, TypeGuard

import numpy as np
from numpy.typing import NDArray

from renderer.errors import LimitError, MeshError

F64 = NDArray[np.float64]
MAX_COORD = 1e6  # semantics.md section 9
SUPPORTED_EXTENSIONS = frozenset({"KHR_mesh_quantization", "KHR_materials_unlit"})
Resolver = Callable[[str], bytes]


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

    @property
    def vertex_count(self) -> int:
        return int(self.positions.shape[0])

    @property
    def triangle_count(self) -> int:
        return int(self.indices.shape[0])

    def bounds(self) -> tuple[F64, F64]:
        return self.positions.min(axis=0), self.positions.max(axis=0)


@dataclass(frozen=True)
class MeshLimits:
    max_vertices: int = 2_000_000
    max_triangles: int = 4_000_000


# ------------------------------------------------------------------------------------ utilities


def normalize_rows(v: F64) -> F64:
    """Unit rows; a row shorter than 1e-12 becomes 0 (the zero guard of semantics.md section 4)."""
    sq = np.einsum("ij,ij->i", v, v)
    ok = sq >= 1e-24
    out = np.zeros_like(v)
    out[ok] = v[ok] / np.sqrt(sq[ok])[:, None]
    return out


def smooth_normals(positions: F64, indices: NDArray[np.uint32]) -> F64:
    """Area-weighted face normals summed over every vertex at the same position, so split
    vertices (seams, unindexed triangles) still get one smooth normal. Order is unchanged."""
    _, key = np.unique(positions, axis=0, return_inverse=True)
    key = key.reshape(-1)
    tri = positions[indices]
    face = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    acc = np.zeros((int(key.max()) + 1 if key.size else 0, 3))
    for c in range(3):
        np.add.at(acc, key[indices[:, c]], face)
    return normalize_rows(acc[key])


def check_mesh(mesh: Mesh, limits: MeshLimits | None) -> Mesh:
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
    if mesh.vertex_count == 0 or mesh.triangle_count == 0:
        raise MeshError("has no triangles")
    check_coordinates(mesh.positions)
    return mesh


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


# ------------------------------------------------------------------------------------- builtins


def _grid_indices(nu: int, nv: int) -> NDArray[np.uint32]:
    """Triangles of an nu x nv grid that wraps in both directions."""
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    tris = np.stack([np.stack([a, b, c], -1), np.stack([a, c, d], -1)], axis=2)
    return tris.reshape(-1, 3).astype(np.uint32)


def _tube(center: F64, normal: F64, binormal: F64, radius: float, nv: int) -> tuple[F64, F64, F64]:
    theta = np.arange(nv) * (2 * np.pi / nv)
    ct, st = np.cos(theta)[None, :, None], np.sin(theta)[None, :, None]
    offs = ct * normal[:, None, :] + st * binormal[:, None, :]
    pos = center[:, None, :] + radius * offs
    nu = center.shape[0]
    u = np.repeat(np.arange(nu) / nu, nv)
    v = np.tile(np.arange(nv) / nv, nu)
    return pos.reshape(-1, 3), offs.reshape(-1, 3), np.stack([u, v], -1)


def builtin(name: str, detail: int, limits: MeshLimits | None = None) -> Mesh:
    """A builtin shape. Shapes are deterministic, so each (name, detail) is built once and
    shared, read-only (the icosphere of detail 5 takes about 5 ms to subdivide). The limits are
    checked on the vertex count before anything is built."""
    count = builtin_vertex_count(name, detail)
    if limits is not None and count > limits.max_vertices:
        raise LimitError(
            ("mesh",),
            f"builtin {name} of detail {detail} has {count} vertices; the limit is {limits.max_vertices}",
        )
    mesh = (
        _builtin(name, detail) if count <= CACHED_BUILTIN_VERTICES else _make_builtin(name, detail)
    )
    if limits is not None:
        check_mesh(mesh, limits)
    return mesh


CACHED_BUILTIN_VERTICES = 200_000


def builtin_vertex_count(name: str, detail: int) -> int:
    counts: dict[str, int] = {
        "sphere": 10 * 4**detail + 2,
        "torus": (8 << detail) * (4 << detail),
        "knot": (32 << detail) * (2 << detail),
        "cube": 24,
    }
    if name not in counts:
        raise MeshError(f"unknown builtin {name!r}", ("mesh", "builtin"))
    return counts[name]


@functools.lru_cache(maxsize=16)
def _builtin(name: str, detail: int) -> Mesh:
    mesh = _make_builtin(name, detail)
    for arr in (mesh.positions, mesh.normals, mesh.indices, mesh.uv0):
        if arr is not None:
            arr.flags.writeable = False
    return mesh


def _make_builtin(name: str, detail: int) -> Mesh:
    if name == "sphere":
        import trimesh  # deferred: trimesh is only needed for this shape

        ico = trimesh.creation.icosphere(subdivisions=detail, radius=1.0)
        pos = np.asarray(ico.vertices, dtype=np.float64)
        idx = np.asarray(ico.faces, dtype=np.uint32)
        nor = normalize_rows(pos)
        uv = np.stack(
            [
                0.5 + np.arctan2(pos[:, 0], pos[:, 2]) / (2 * np.pi),
                0.5 + np.arcsin(np.clip(pos[:, 1], -1, 1)) / np.pi,
            ],
            -1,
        )
        return Mesh(pos, nor, idx, uv0=uv)
    if name == "torus":
        nu, nv = 8 << detail, 4 << detail
        phi = np.arange(nu) * (2 * np.pi / nu)
        center = 0.7 * np.stack([np.cos(phi), np.sin(phi), np.zeros(nu)], -1)
        normal = np.stack([np.cos(phi), np.sin(phi), np.zeros(nu)], -1)
        binormal = np.tile([0.0, 0.0, 1.0], (nu, 1))
        pos, nor, uv = _tube(center, normal, binormal, 0.3, nv)
        return Mesh(pos, nor, _grid_indices(nu, nv), uv0=uv)
    if name == "knot":
        # A (2, 3) torus knot tube; the Frenet frame of a closed curve is periodic, so no seam.
        nu, nv = 32 << detail, 2 << detail
        t = np.arange(nu) * (2 * np.pi / nu)

        def curve(t: NDArray[np.floating[Any]]) -> F64:
            r = 0.55 + 0.25 * np.cos(3 * t)
            out: F64 = np.stack([r * np.cos(2 * t), r * np.sin(2 * t), 0.25 * np.sin(3 * t)], -1)
            return out

        h = 1e-4
        c = curve(t)
        d1 = (curve(t + h) - curve(t - h)) / (2 * h)
        d2 = (curve(t + h) - 2 * c + curve(t - h)) / (h * h)
        tangent = normalize_rows(d1)
        binormal = normalize_rows(np.cross(d1, d2))
        normal = np.cross(binormal, tangent)
        # (normal, -binormal, tangent) is the torus's handedness, so triangles face outwards
        pos, nor, uv = _tube(c, normal, -binormal, 0.12, nv)
        return Mesh(pos, nor, _grid_indices(nu, nv), uv0=uv)
    if name == "cube":
        # 24 vertices: each face its own four, so every face keeps its flat normal.
        pos_l: list[F64] = []
        nor_l: list[F64] = []
        uv_l: list[tuple[float, float]] = []
        idx_l: list[tuple[int, int, int]] = []
        for axis in range(3):
            for sign in (1.0, -1.0):
                n = np.zeros(3)
                n[axis] = sign
                u_ax, v_ax = np.roll(np.eye(3), -(axis + 1), axis=0)[:2] * np.array([[sign], [1.0]])
                base = len(pos_l)
                for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                    pos_l.append(n + du * u_ax + dv * v_ax)
                    nor_l.append(n)
                    uv_l.append(((du + 1) / 2, (dv + 1) / 2))
                idx_l += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
        return Mesh(
            0.5 * np.array(pos_l),
            np.array(nor_l),
            np.array(idx_l, dtype=np.uint32),
            uv0=np.array(uv_l, dtype=np.float64),
        )
    raise MeshError(f"unknown builtin {name!r}", ("mesh", "builtin"))


# ----------------------------------------------------------------------------------------- glTF

_COMPONENTS = {
    5120: (np.int8, 127.0),
    5121: (np.uint8, 255.0),
    5122: (np.int16, 32767.0),
    5123: (np.uint16, 65535.0),
    5125: (np.uint32, None),
    5126: (np.float32, None),
}
_TYPE_SIZE = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_GLB_MAGIC = b"glTF"
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942
# the accessor types each attribute may have (glTF 2.0 section 3.7.2.1); TEXCOORD takes VEC2 only
_ATTRIBUTE_TYPES = {
    "POSITION": ("VEC3",),
    "NORMAL": ("VEC3",),
    "COLOR_0": ("VEC3", "VEC4"),
    "COLOR_1": ("VEC3", "VEC4"),
    "TEXCOORD_0": ("VEC2",),
    "TEXCOORD_1": ("VEC2",),
}
_INDEX_COMPONENTS = (5121, 5123, 5125)  # unsigned byte, short, int
MAX_STRIDE = 252  # glTF 2.0 bufferView.byteStride maximum

Loc = tuple[str | int, ...]


def _whole(value: Any, loc: Loc, lo: int = 0, hi: int | None = None) -> int:
    """A JSON whole number in [lo, hi]. Every count, offset, length and stride of the model
    goes through here before numpy sees it: a negative byteStride passed the bounds check and
    made the strided read run outside the buffer (a segfault, found by fuzzing)."""
    if (
        isinstance(value, bool)
        or not isinstance(value, int)
        or value < lo
        or (hi is not None and value > hi)
    ):
        bound = f"from {lo} to {hi}" if hi is not None else f"of at least {lo}"
        raise MeshError(f"must be a whole number {bound}, not {_shown(value)}", loc)
    return value


def _is_index(value: Any, n: int) -> TypeGuard[int]:
    """A JSON whole number that indexes a list of n (true and false are not numbers)."""
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value < n


def _shown(value: Any) -> str:
    """A value as an error message quotes it: its repr, cut to 40 characters."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _object(value: Any, loc: Loc) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise MeshError(f"must be a JSON object, not {type(value).__name__}", loc)
    return value


def _array(value: Any, loc: Loc) -> list[Any]:
    if not isinstance(value, list):
        raise MeshError(f"must be a list, not {type(value).__name__}", loc)
    return value


def _numbers(value: Any, n: int, loc: Loc) -> F64:
    """A list of n finite JSON numbers."""
    if (
        not isinstance(value, list)
        or len(value) != n
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        or not all(math.isfinite(v) for v in value)
    ):
        raise MeshError(f"must be a list of {n} finite numbers", loc)
    return np.asarray(value, dtype=np.float64)


def parse_glb(data: bytes) -> tuple[dict[str, Any], bytes | None]:
    if len(data) < 20 or data[:4] != _GLB_MAGIC:
        raise MeshError("is not a GLB file (no 'glTF' magic)")
    version, length = struct.unpack_from("<II", data, 4)
    if version != 2:
        raise MeshError(f"GLB version {version} is not supported (glTF 2.0 only)")
    if length > len(data):
        raise MeshError(f"GLB header says {length} bytes but the file has {len(data)}")
    offset, doc, binary = 12, None, None
    while offset + 8 <= length:
        chunk_len, chunk_type = struct.unpack_from("<II", data, offset)
        body = data[offset + 8 : offset + 8 + chunk_len]
        if len(body) != chunk_len:
            raise MeshError("GLB chunk runs past the end of the file")
        if chunk_type == _CHUNK_JSON and doc is None:
            try:
                doc = json.loads(body.decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
                raise MeshError(f"GLB JSON chunk is not valid JSON: {e}") from None
        elif chunk_type == _CHUNK_BIN and binary is None:
            binary = bytes(body)
        offset = _next_chunk(data, offset + 8 + chunk_len, length)
    if not isinstance(doc, dict):
        raise MeshError("GLB has no JSON chunk")
    return doc, binary


def _next_chunk(data: bytes, end: int, length: int) -> int:
    """Chunks are padded to 4 bytes; some writers (trimesh's pins.glb) omit the padding, so
    take the unpadded offset when only it holds a known chunk header."""
    aligned = end + (-end % 4)

    def known(at: int) -> bool:
        if at + 8 > length:
            return False
        chunk_len, chunk_type = struct.unpack_from("<II", data, at)
        return chunk_type in (_CHUNK_JSON, _CHUNK_BIN) and at + 8 + chunk_len <= length

    return end if aligned != end and not known(aligned) and known(end) else aligned


def _decode_data_uri(uri: str, where: str) -> bytes:
    head, sep, payload = uri.partition(",")
    if not sep or not head.endswith(";base64"):
        raise MeshError(f"{where}: only base64 data: URIs are supported")
    try:
        return base64.b64decode(payload, validate=True)
    except (binascii.Error, ValueError):
        raise MeshError(f"{where}: data: URI is not valid base64") from None


def _check_uris(doc: dict[str, Any], resolver: Resolver | None, source: str) -> None:
    """Refuse every external URI before anything is decoded: the service never opens a path or
    URL that a request names."""
    for kind in ("buffers", "images"):
        items = doc.get(kind, [])
        if not isinstance(items, list):
            raise MeshError(f"{kind} must be a list", ("mesh", source, kind))
        for i, item in enumerate(items):
            uri = item.get("uri") if isinstance(item, dict) else None
            if uri is None:
                continue
            if not isinstance(uri, str):
                raise MeshError("uri must be a string", ("mesh", source, kind, i, "uri"))
            if uri.startswith("data:"):
                continue
            if resolver is None:
                shown = uri if len(uri) <= 80 else uri[:77] + "..."
                raise MeshError(
                    f"external URI {shown!r} refused: only data: URIs are accepted (embed the "
                    "data, or send a .glb)",
                    ("mesh", source, kind, i, "uri"),
                )


class _Gltf:
    """One glTF document's buffers, views and accessors, read with every index, count and
    offset checked first: a malformed model gets a MeshError naming its field, never a numpy
    error, an unbounded allocation or a read outside a buffer."""

    def __init__(
        self,
        doc: dict[str, Any],
        binary: bytes | None,
        resolver: Resolver | None,
        source: str,
        max_count: int,
    ):
        self.doc = doc
        self.source = source
        self.max_count = max_count
        asset = doc.get("asset")
        if not isinstance(asset, dict) or not str(asset.get("version", "")).startswith("2"):
            raise MeshError(
                "not a glTF 2.0 document (asset.version must be 2.x)", ("mesh", source, "asset")
            )
        required = doc.get("extensionsRequired", [])
        if not isinstance(required, list) or not all(isinstance(e, str) for e in required):
            raise MeshError(
                "must be a list of extension names", ("mesh", source, "extensionsRequired")
            )
        unsupported = sorted(set(required) - SUPPORTED_EXTENSIONS)
        if unsupported:
            raise MeshError(
                f"requires unsupported extensions {unsupported}; supported: {sorted(SUPPORTED_EXTENSIONS)}",
                ("mesh", source, "extensionsRequired"),
            )
        _check_uris(doc, resolver, source)
        self.buffers: list[bytes] = []
        for i, buf in enumerate(self._list("buffers")):
            loc = self._loc("buffers", i)
            buf = _object(buf, loc)
            uri = buf.get("uri")
            if uri is None:
                if binary is None:
                    raise MeshError("buffer has no uri and there is no GLB binary chunk", loc)
                data = binary
            elif uri.startswith("data:"):
                data = _decode_data_uri(uri, f"buffers[{i}]")
            else:
                assert resolver is not None  # _check_uris refused it otherwise
                data = resolver(uri)
            length = _whole(buf.get("byteLength", len(data)), (*loc, "byteLength"))
            if len(data) < length:
                raise MeshError(
                    f"buffer has {len(data)} bytes, fewer than its byteLength {length}", loc
                )
            self.buffers.append(data)
        self.resolver = resolver

    def _loc(self, *parts: str | int) -> Loc:
        return ("mesh", self.source, *parts)

    def _list(self, key: str) -> list[Any]:
        return _array(self.doc.get(key, []), self._loc(key))

    def _get(self, key: str, i: Any) -> dict[str, Any]:
        items = self._list(key)
        if not _is_index(i, len(items)) or not isinstance(items[i], dict):
            raise MeshError(f"{key}[{_shown(i)}] does not exist", self._loc(key))
        item: dict[str, Any] = items[i]
        return item

    def buffer_view(self, i: Any) -> tuple[memoryview, int | None]:
        view = self._get("bufferViews", i)
        loc = self._loc("bufferViews", i)
        b = view.get("buffer")
        if not _is_index(b, len(self.buffers)):
            raise MeshError(f"bufferViews[{i}] names a missing buffer", loc)
        start = _whole(view.get("byteOffset", 0), (*loc, "byteOffset"))
        length = _whole(view.get("byteLength"), (*loc, "byteLength"), lo=1)
        data = self.buffers[b]
        if start + length > len(data):
            raise MeshError(
                f"bufferViews[{i}] spans bytes {start}..{start + length} of a {len(data)}-byte buffer",
                loc,
            )
        stride = view.get("byteStride")
        if stride is not None:
            stride = _whole(stride, (*loc, "byteStride"), lo=4, hi=MAX_STRIDE)
        return memoryview(data)[start : start + length], stride

    def _read(
        self, view_index: Any, offset: int, ctype: int, ncomp: int, count: int, where: Loc
    ) -> NDArray[Any]:
        dtype, _ = _COMPONENTS[ctype]
        itemsize = np.dtype(dtype).itemsize
        elem = itemsize * ncomp
        view, stride = self.buffer_view(view_index)
        stride = stride or elem
        if stride < elem:
            # rows would overlap: glTF requires byteStride >= the element size
            raise MeshError(
                f"byteStride {stride} of bufferViews[{view_index}] is less than the "
                f"{elem}-byte element it holds",
                where,
            )
        need = offset + stride * (count - 1) + elem if count else 0
        if need > len(view):
            raise MeshError(
                f"needs {need} bytes but its buffer view has {len(view)} "
                "(buffer shorter than its accessor)",
                where,
            )
        if count == 0:
            return np.zeros((0, ncomp), dtype=dtype)
        if stride == elem:
            raw = np.frombuffer(view, dtype=dtype, count=count * ncomp, offset=offset)
            return raw.reshape(count, ncomp)
        # in bounds: offset >= 0, stride >= elem and the last row ends by len(view) (checked)
        rows = np.lib.stride_tricks.as_strided(
            np.frombuffer(view, dtype=np.uint8, offset=offset),
            shape=(count, elem),
            strides=(stride, 1),
        )
        return np.ascontiguousarray(rows).view(dtype).reshape(count, ncomp)

    def accessor(
        self,
        i: Any,
        *,
        as_float: bool = True,
        types: tuple[str, ...] | None = None,
        components: tuple[int, ...] | None = None,
        use: str = "",
    ) -> NDArray[Any]:
        acc = self._get("accessors", i)
        loc = self._loc("accessors", i)
        ctype = acc.get("componentType")
        if isinstance(ctype, bool) or not isinstance(ctype, int) or ctype not in _COMPONENTS:
            raise MeshError(
                f"accessors[{i}] has unknown componentType {ctype!r}", (*loc, "componentType")
            )
        if components is not None and ctype not in components:
            raise MeshError(
                f"accessors[{i}] has componentType {ctype}; {use} needs one of {list(components)}",
                (*loc, "componentType"),
            )
        kind = acc.get("type", "")
        ncomp = _TYPE_SIZE.get(kind, 0) if isinstance(kind, str) else 0
        if not ncomp:
            raise MeshError(f"accessors[{i}] has unknown type {kind!r}", (*loc, "type"))
        if types is not None and kind not in types:
            raise MeshError(
                f"accessors[{i}] is {kind}; {use} must be {' or '.join(types)}", (*loc, "type")
            )
        # bounded before anything is allocated: an accessor without a bufferView is zeros
        count = _whole(acc.get("count", 0), (*loc, "count"), hi=self.max_count)
        if "bufferView" in acc:
            offset = _whole(acc.get("byteOffset", 0), (*loc, "byteOffset"))
            data = self._read(acc["bufferView"], offset, ctype, ncomp, count, loc).copy()
        else:
            data = np.zeros((count, ncomp), dtype=_COMPONENTS[ctype][0])
        if "sparse" in acc:
            self._apply_sparse(data, _object(acc["sparse"], (*loc, "sparse")), ctype, ncomp, loc)
        if not as_float:
            return data
        with np.errstate(invalid="ignore"):  # a signalling NaN warns; refused just below
            out = data.astype(np.float64)
        scale = _COMPONENTS[ctype][1]
        if acc.get("normalized") and scale is not None:
            out = out / scale
            if ctype in (5120, 5122):
                out = np.maximum(out, -1.0)  # glTF: signed normalised values clamp at -1
        if not np.isfinite(out).all():
            raise MeshError(f"accessors[{i}] holds a NaN or infinite value", loc)
        return out

    def attribute(self, attrs: dict[str, Any], name: str) -> F64:
        """A primitive's attribute `name` as floats, of the accessor type glTF allows it."""
        return self.accessor(attrs[name], types=_ATTRIBUTE_TYPES[name], use=name)

    def _apply_sparse(
        self, data: NDArray[Any], sparse: dict[str, Any], ctype: int, ncomp: int, loc: Loc
    ) -> None:
        count = data.shape[0]
        n = _whole(sparse.get("count"), (*loc, "sparse", "count"), lo=1, hi=max(count, 1))
        ind = _object(sparse.get("indices"), (*loc, "sparse", "indices"))
        ictype = ind.get("componentType")
        if isinstance(ictype, bool) or ictype not in _INDEX_COMPONENTS:
            raise MeshError("sparse indices must be unsigned", (*loc, "sparse", "indices"))
        idx = self._read(
            ind.get("bufferView"),
            _whole(ind.get("byteOffset", 0), (*loc, "sparse", "indices", "byteOffset")),
            ictype,
            1,
            n,
            (*loc, "sparse", "indices"),
        )
        vals = _object(sparse.get("values"), (*loc, "sparse", "values"))
        values = self._read(
            vals.get("bufferView"),
            _whole(vals.get("byteOffset", 0), (*loc, "sparse", "values", "byteOffset")),
            ctype,
            ncomp,
            n,
            (*loc, "sparse", "values"),
        )
        idx = idx.reshape(-1).astype(np.int64)
        if idx.max() >= count:
            raise MeshError(f"sparse index beyond count {count}", (*loc, "sparse", "indices"))
        data[idx] = values

    def images(self) -> tuple[bytes, ...]:
        out = []
        for i, img in enumerate(self._list("images")):
            img = _object(img, self._loc("images", i))
            if "bufferView" in img:
                view, _ = self.buffer_view(img["bufferView"])
                out.append(bytes(view))
            elif isinstance(img.get("uri"), str) and img["uri"].startswith("data:"):
                out.append(_decode_data_uri(img["uri"], f"images[{i}]"))
            elif "uri" in img and self.resolver is not None:
                out.append(self.resolver(img["uri"]))
            else:
                out.append(b"")
        return tuple(out)

    def node_order(self) -> Iterator[tuple[dict[str, Any], F64]]:
        """Nodes with their world matrices, depth first in the order the scene lists them.
        glTF nodes form trees (section 3.5.1): a node reached twice, through a cycle or two
        parents, is refused, which also bounds the walk by the node count."""
        nodes = self._list("nodes")
        scenes = self._list("scenes")
        if scenes:
            s = self.doc.get("scene", 0)
            roots = _array(self._get("scenes", s).get("nodes", []), self._loc("scenes", s, "nodes"))
        else:
            children: set[Any] = set()
            for i, n in enumerate(nodes):
                kids = _object(n, self._loc("nodes", i)).get("children", [])
                children.update(
                    c for c in _array(kids, self._loc("nodes", i, "children")) if isinstance(c, int)
                )
            roots = [i for i in range(len(nodes)) if i not in children]
        seen: set[int] = set()
        stack = [(r, np.eye(4), 0) for r in reversed(roots)]
        while stack:
            i, parent, depth = stack.pop()
            if depth > 64:
                raise MeshError("node hierarchy deeper than 64", self._loc("nodes"))
            node = self._get("nodes", i)
            if i in seen:
                raise MeshError(
                    f"nodes[{i}] is reached twice (a cycle, or two parents): glTF nodes form trees",
                    self._loc("nodes", i),
                )
            seen.add(i)
            world = parent @ _local_matrix(node, self._loc("nodes", i))
            yield node, world
            kids = _array(node.get("children", []), self._loc("nodes", i, "children"))
            for c in reversed(kids):
                stack.append((c, world, depth + 1))


def _local_matrix(node: dict[str, Any], loc: Loc) -> F64:
    if "matrix" in node:
        return _numbers(node["matrix"], 16, (*loc, "matrix")).reshape(4, 4).T  # column-major
    t = _numbers(node.get("translation", [0, 0, 0]), 3, (*loc, "translation"))
    x, y, z, w = _numbers(node.get("rotation", [0, 0, 0, 1]), 4, (*loc, "rotation"))
    s = _numbers(node.get("scale", [1, 1, 1]), 3, (*loc, "scale"))
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    m = np.eye(4)
    m[:3, :3] = r * s[None, :]
    m[:3, 3] = t
    return m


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
    g = _Gltf(doc, binary, resolver, source, max_count)
    pos_l: list[F64] = []
    nor_l: list[F64] = []
    idx_l: list[NDArray[np.int64]] = []
    extra: dict[str, list[Any]] = {
        k: [] for k in ("COLOR_0", "COLOR_1", "TEXCOORD_0", "TEXCOORD_1")
    }
    base = 0
    for node, world in g.node_order():
        if "mesh" not in node:
            continue
        mesh = g._get("meshes", node["mesh"])
        with np.errstate(over="ignore", invalid="ignore"):
            # a huge scale overflows the determinant; check_coordinates refuses its vertices
            det = np.linalg.det(world[:3, :3])
            normal_m = (
                np.linalg.inv(world[:3, :3]).T
                if math.isfinite(det) and abs(det) > 1e-300
                else np.zeros((3, 3))
            )
        mesh_loc = g._loc("meshes", node["mesh"])
        for p, prim in enumerate(_array(mesh.get("primitives", []), (*mesh_loc, "primitives"))):
            where = (*mesh_loc, "primitives", p)
            prim = _object(prim, where)
            mode = _whole(prim.get("mode", 4), (*where, "mode"), hi=6)
            if mode not in (4, 5, 6):
                _triangles(mode, np.zeros(0, dtype=np.int64), where)
            attrs = _object(prim.get("attributes", {}), (*where, "attributes"))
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
                    count = g._get("accessors", attrs[name]).get("count")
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
                    components=_INDEX_COMPONENTS,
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


def decode_base64(text: str, loc: tuple[str | int, ...]) -> bytes:
    try:
        return base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError):
        raise MeshError("is not valid base64", loc) from None


def load_file(path: str, *, limits: MeshLimits | None = None) -> Mesh:
    """The command line's `mesh.file`: a .glb or .gltf on disk, whose own relative files
    (buffers, images) are read from beside it."""
    from pathlib import Path

    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise MeshError(f"cannot read {path}: {e.strerror}", ("mesh", "file")) from None
    root = p.parent.resolve()

    def resolver(uri: str) -> bytes:
        from urllib.parse import unquote, urlparse

        if urlparse(uri).scheme:
            raise MeshError(
                f"URI {uri!r} refused: only relative file names and data: URIs", ("mesh", "file")
            )
        target = (root / unquote(uri)).resolve()
        if not target.is_relative_to(root):
            raise MeshError(f"URI {uri!r} points outside the model's folder", ("mesh", "file"))
        try:
            return target.read_bytes()
        except OSError as e:
            raise MeshError(
                f"cannot read {uri!r} next to the model: {e.strerror}", ("mesh", "file")
            ) from None

    if data[:4] == _GLB_MAGIC:
        return from_glb(data, resolver=resolver, limits=limits, source="file")
    try:
        doc = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise MeshError(f"{path} is neither GLB nor glTF JSON: {e}", ("mesh", "file")) from None
    return from_gltf(doc, resolver=resolver, limits=limits, source="file")


def frame(mesh: Mesh, fov_y_deg: float) -> tuple[F64, F64, float]:
    """Eye and target that fit the mesh's bounding sphere in fov_y (api.md: camera absent)."""
    lo, hi = mesh.bounds()
    center = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo) / 2) or 1.0
    dist = radius / math.sin(math.radians(fov_y_deg) / 2)
    return center + np.array([0.0, 0.0, dist]), center, radius
