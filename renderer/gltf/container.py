"""A glTF document's container: GLB chunks, data: URIs, buffers, views and accessors, read with
every index, count, offset and stride checked before numpy sees a byte."""

from __future__ import annotations

import base64
import binascii
import json
import math
import struct
import sys
from collections.abc import Callable
from typing import Any, TypeGuard

import numpy as np
from numpy.typing import NDArray

from renderer import budget
from renderer.errors import MeshError
from renderer.mesh import F64

# the extensions toonlit honours (a model may require these and still load)
SUPPORTED_EXTENSIONS = frozenset(
    {
        "KHR_mesh_quantization",
        "KHR_materials_unlit",
        "KHR_draco_mesh_compression",
        "EXT_meshopt_compression",
        "KHR_meshopt_compression",
        "EXT_mesh_gpu_instancing",
        "KHR_texture_transform",
        "EXT_texture_webp",
        "KHR_lights_punctual",  # gltf_lights (renderer/gltf/lights.py)
    }
)
Resolver = Callable[[str], bytes]

COMPONENTS = {
    5120: (np.int8, 127.0),
    5121: (np.uint8, 255.0),
    5122: (np.int16, 32767.0),
    5123: (np.uint16, 65535.0),
    5125: (np.uint32, None),
    5126: (np.float32, None),
}
TYPE_SIZE = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
GLB_MAGIC = b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
# the accessor types each attribute may have (glTF 2.0 section 3.7.2.1); TEXCOORD takes VEC2 only
ATTRIBUTE_TYPES = {
    "POSITION": ("VEC3",),
    "NORMAL": ("VEC3",),
    "COLOR_0": ("VEC3", "VEC4"),
    "COLOR_1": ("VEC3", "VEC4"),
    "TEXCOORD_0": ("VEC2",),
    "TEXCOORD_1": ("VEC2",),
}
INDEX_COMPONENTS = (5121, 5123, 5125)  # unsigned byte, short, int
MAX_STRIDE = 252  # glTF 2.0 bufferView.byteStride maximum

Loc = tuple[str | int, ...]


def whole(value: Any, loc: Loc, lo: int = 0, hi: int | None = None) -> int:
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
        raise MeshError(f"must be a whole number {bound}, not {shown(value)}", loc)
    return value


def is_index(value: Any, n: int) -> TypeGuard[int]:
    """A JSON whole number that indexes a list of n (true and false are not numbers)."""
    return isinstance(value, int) and not isinstance(value, bool) and 0 <= value < n


def shown(value: Any) -> str:
    """A value as an error message quotes it: its repr, cut to 40 characters."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def as_object(value: Any, loc: Loc) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise MeshError(f"must be a JSON object, not {type(value).__name__}", loc)
    return value


def as_array(value: Any, loc: Loc) -> list[Any]:
    if not isinstance(value, list):
        raise MeshError(f"must be a list, not {type(value).__name__}", loc)
    return value


def numbers(value: Any, n: int, loc: Loc) -> F64:
    """A list of n finite JSON numbers."""
    if not isinstance(value, list) or len(value) != n:
        raise MeshError(f"must be a list of {n} finite numbers", loc)
    for v in value:  # one pass: this runs for every node of a large file
        if type(v) is not float and (type(v) is bool or not isinstance(v, (int, float))):
            raise MeshError(f"must be a list of {n} finite numbers", loc)
        # an integer beyond any double is not finite either (math.isfinite would raise)
        if not (math.isfinite(v) if type(v) is float else abs(v) <= sys.float_info.max):
            raise MeshError(f"must be a list of {n} finite numbers", loc)
    return np.asarray(value, dtype=np.float64)


def parse_glb(data: bytes) -> tuple[dict[str, Any], bytes | None]:
    if len(data) < 20 or data[:4] != GLB_MAGIC:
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
        if chunk_type == CHUNK_JSON and doc is None:
            try:
                doc = json.loads(body.decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
                raise MeshError(f"GLB JSON chunk is not valid JSON: {e}") from None
        elif chunk_type == CHUNK_BIN and binary is None:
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
        return chunk_type in (CHUNK_JSON, CHUNK_BIN) and at + 8 + chunk_len <= length

    return end if aligned != end and not known(aligned) and known(end) else aligned


def decode_data_uri(uri: str, where: str) -> bytes:
    head, sep, payload = uri.partition(",")
    if not sep or not head.endswith(";base64"):
        raise MeshError(f"{where}: only base64 data: URIs are supported")
    try:
        return base64.b64decode(payload, validate=True)
    except (binascii.Error, ValueError):
        raise MeshError(f"{where}: data: URI is not valid base64") from None


def check_uris(doc: dict[str, Any], resolver: Resolver | None, source: str) -> None:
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


class Gltf:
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
        decode_limit: int | None = None,
    ):
        self.doc = doc
        self.source = source
        self.max_count = max_count
        # bytes that compressed data may decode to in all (compression.py): by default 48 a
        # vertex for the longest accessor
        self.decode_limit = 48 * max_count if decode_limit is None else decode_limit
        self.decode_budget = self.decode_limit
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
        check_uris(doc, resolver, source)
        self.buffers: list[bytes] = []
        decoded_only = self._meshopt_targets()
        for i, buf in enumerate(self.items("buffers")):
            loc = self.loc("buffers", i)
            buf = as_object(buf, loc)
            uri = buf.get("uri")
            glb_chunk = i == 0 and binary is not None  # glTF 2.0 section 4.4.3.3: buffer 0
            if uri is None and (
                self._meshopt_fallback(buf) or (not glb_chunk and i in decoded_only)
            ):
                # a placeholder (EXT_meshopt_compression allows one with only byteLength, with
                # or without the fallback flag): every view into it is decoded from the extension
                self.buffers.append(b"")
                continue
            if uri is None:
                if not glb_chunk or binary is None:
                    raise MeshError(
                        "buffer has no uri and is not the GLB binary chunk (buffer 0 of a .glb)"
                        if binary is not None
                        else "buffer has no uri and there is no GLB binary chunk",
                        loc,
                    )
                data = binary
            elif uri.startswith("data:"):
                data = decode_data_uri(uri, f"buffers[{i}]")
            else:
                assert resolver is not None  # check_uris refused it otherwise
                data = resolver(uri)
            length = whole(buf.get("byteLength", len(data)), (*loc, "byteLength"))
            if len(data) < length:
                raise MeshError(
                    f"buffer has {len(data)} bytes, fewer than its byteLength {length}", loc
                )
            self.buffers.append(data)
        self.resolver = resolver
        self._decoded: dict[int, bytes] = {}
        # set while the model is placed at several poses (scene.poses): decoded accessors and
        # compressed primitives, kept so that each pose reads and decodes nothing again
        self.memo: dict[Any, Any] | None = None

    def _meshopt_targets(self) -> set[int]:
        """The buffers that only EXT_meshopt_compression views point into: placeholders for the
        decoded data, which need no bytes of their own."""
        from renderer.gltf.compression import MESHOPT_NAMES

        decoded: set[int] = set()
        plain: set[int] = set()
        views = self.doc.get("bufferViews")
        for view in views if isinstance(views, list) else []:
            if not isinstance(view, dict) or not isinstance(view.get("buffer"), int):
                continue
            ext = view.get("extensions")
            meshopt = isinstance(ext, dict) and any(
                isinstance(ext.get(n), dict) for n in MESHOPT_NAMES
            )
            (decoded if meshopt else plain).add(view["buffer"])
        return decoded - plain

    @staticmethod
    def _meshopt_fallback(buf: dict[str, Any]) -> bool:
        from renderer.gltf.compression import MESHOPT_NAMES

        ext = buf.get("extensions")
        return isinstance(ext, dict) and any(
            isinstance(ext.get(n), dict) and ext[n].get("fallback") is True for n in MESHOPT_NAMES
        )

    def extension(self, item: dict[str, Any], name: str, loc: Loc) -> dict[str, Any] | None:
        """`item.extensions[name]` as an object, or None when absent."""
        ext = item.get("extensions")
        if ext is None:
            return None
        ext = as_object(ext, (*loc, "extensions"))
        if name not in ext:
            return None
        return as_object(ext[name], (*loc, "extensions", name))

    def charge(self, count: Any, size: Any, loc: Loc) -> None:
        """Takes count x size bytes of compressed data's output from the decode budget, before
        the decoder runs."""
        if isinstance(count, int) and isinstance(size, int) and count > 0 and size > 0:
            budget.current().charge(count * size, loc, "compressed data's output")
            self.decode_budget -= count * size
            if self.decode_budget < 0:
                raise MeshError(
                    "compressed data would decode to more than the mesh limits allow "
                    f"({self.decode_limit} bytes in all)",
                    loc,
                )

    def loc(self, *parts: str | int) -> Loc:
        return ("mesh", self.source, *parts)

    def items(self, key: str) -> list[Any]:
        return as_array(self.doc.get(key, []), self.loc(key))

    def item(self, key: str, i: Any) -> dict[str, Any]:
        items = self.items(key)
        if not is_index(i, len(items)) or not isinstance(items[i], dict):
            raise MeshError(f"{key}[{shown(i)}] does not exist", self.loc(key))
        item: dict[str, Any] = items[i]
        return item

    def buffer_view(self, i: Any) -> tuple[memoryview, int | None]:
        view = self.item("bufferViews", i)
        loc = self.loc("bufferViews", i)
        from renderer.gltf.compression import MESHOPT_NAMES

        for name in MESHOPT_NAMES:
            ext = self.extension(view, name, loc)
            if ext is not None:
                return self._meshopt_view(i, view, ext, (*loc, "extensions", name))
        b = view.get("buffer")
        if not is_index(b, len(self.buffers)):
            raise MeshError(f"bufferViews[{i}] names a missing buffer", loc)
        start = whole(view.get("byteOffset", 0), (*loc, "byteOffset"))
        length = whole(view.get("byteLength"), (*loc, "byteLength"), lo=1)
        data = self.buffers[b]
        if start + length > len(data):
            raise MeshError(
                f"bufferViews[{i}] spans bytes {start}..{start + length} of a {len(data)}-byte buffer",
                loc,
            )
        stride = view.get("byteStride")
        if stride is not None:
            stride = whole(stride, (*loc, "byteStride"), lo=4, hi=MAX_STRIDE)
        return memoryview(data)[start : start + length], stride

    def _meshopt_view(
        self, i: int, view: dict[str, Any], ext: dict[str, Any], loc: Loc
    ) -> tuple[memoryview, int | None]:
        """A buffer view stored EXT_meshopt_compression-encoded: decoded once, after its
        size is checked (compression.decode_meshopt)."""
        from renderer.gltf.compression import decode_meshopt

        if i not in self._decoded:
            b = ext.get("buffer")
            if not is_index(b, len(self.buffers)):
                raise MeshError(f"names a missing buffer {shown(b)}", (*loc, "buffer"))
            start = whole(ext.get("byteOffset", 0), (*loc, "byteOffset"))
            length = whole(ext.get("byteLength"), (*loc, "byteLength"), lo=1)
            data = self.buffers[b]
            if start + length > len(data):
                raise MeshError(
                    f"spans bytes {start}..{start + length} of a {len(data)}-byte buffer", loc
                )
            whole(ext.get("count"), (*loc, "count"), lo=1, hi=self.max_count)
            self.charge(ext.get("count"), ext.get("byteStride"), loc)
            self._decoded[i] = decode_meshopt(
                ext, data[start : start + length], max_count=self.max_count, loc=loc
            )
        data = self._decoded[i]
        stride = view.get("byteStride")
        if stride is not None:
            stride = whole(stride, (*self.loc("bufferViews", i), "byteStride"), lo=4, hi=MAX_STRIDE)
        length = whole(view.get("byteLength"), (*self.loc("bufferViews", i), "byteLength"), lo=1)
        return memoryview(data)[:length], stride

    def _read(
        self, view_index: Any, offset: int, ctype: int, ncomp: int, count: int, where: Loc
    ) -> NDArray[Any]:
        dtype, _ = COMPONENTS[ctype]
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
        if self.memo is None:
            return self._accessor(i, as_float=as_float, types=types, components=components, use=use)
        key = ("accessor", i if is_index(i, 1 << 62) else repr(i), as_float, types, components)
        if key not in self.memo:
            arr = self._accessor(i, as_float=as_float, types=types, components=components, use=use)
            arr.flags.writeable = False  # shared by every pose
            self.memo[key] = arr
        kept: NDArray[Any] = self.memo[key]
        return kept

    def _accessor(
        self,
        i: Any,
        *,
        as_float: bool,
        types: tuple[str, ...] | None,
        components: tuple[int, ...] | None,
        use: str,
    ) -> NDArray[Any]:
        acc = self.item("accessors", i)
        loc = self.loc("accessors", i)
        ctype = acc.get("componentType")
        if isinstance(ctype, bool) or not isinstance(ctype, int) or ctype not in COMPONENTS:
            raise MeshError(
                f"accessors[{i}] has unknown componentType {ctype!r}", (*loc, "componentType")
            )
        if components is not None and ctype not in components:
            raise MeshError(
                f"accessors[{i}] has componentType {ctype}; {use} needs one of {list(components)}",
                (*loc, "componentType"),
            )
        kind = acc.get("type", "")
        ncomp = TYPE_SIZE.get(kind, 0) if isinstance(kind, str) else 0
        if not ncomp:
            raise MeshError(f"accessors[{i}] has unknown type {kind!r}", (*loc, "type"))
        if types is not None and kind not in types:
            raise MeshError(
                f"accessors[{i}] is {kind}; {use} must be {' or '.join(types)}", (*loc, "type")
            )
        # bounded before anything is allocated: an accessor without a bufferView is zeros
        count = whole(acc.get("count", 0), (*loc, "count"), hi=self.max_count)
        # the copy read from the buffer and the float64 array made of it
        itemsize = np.dtype(COMPONENTS[ctype][0]).itemsize
        budget.current().charge(
            count * ncomp * (itemsize + (8 if as_float else 0)),
            (*loc, "count"),
            f"accessors[{i}] ({count:,} x {kind}{f' for {use}' if use else ''})",
        )
        if "bufferView" in acc:
            offset = whole(acc.get("byteOffset", 0), (*loc, "byteOffset"))
            data = self._read(acc["bufferView"], offset, ctype, ncomp, count, loc).copy()
        else:
            data = np.zeros((count, ncomp), dtype=COMPONENTS[ctype][0])
        if "sparse" in acc:
            self._apply_sparse(data, as_object(acc["sparse"], (*loc, "sparse")), ctype, ncomp, loc)
        if not as_float:
            return data
        with np.errstate(invalid="ignore"):  # a signalling NaN warns; refused just below
            out = data.astype(np.float64)
        scale = COMPONENTS[ctype][1]
        if acc.get("normalized") and scale is not None:
            out = out / scale
            if ctype in (5120, 5122):
                out = np.maximum(out, -1.0)  # glTF: signed normalised values clamp at -1
        if not np.isfinite(out).all():
            raise MeshError(f"accessors[{i}] holds a NaN or infinite value", loc)
        return out

    def attribute(self, attrs: dict[str, Any], name: str) -> F64:
        """A primitive's attribute `name` as floats, of the accessor type glTF allows it."""
        return self.accessor(attrs[name], types=ATTRIBUTE_TYPES[name], use=name)

    def _apply_sparse(
        self, data: NDArray[Any], sparse: dict[str, Any], ctype: int, ncomp: int, loc: Loc
    ) -> None:
        count = data.shape[0]
        n = whole(sparse.get("count"), (*loc, "sparse", "count"), lo=1, hi=max(count, 1))
        ind = as_object(sparse.get("indices"), (*loc, "sparse", "indices"))
        ictype = ind.get("componentType")
        if isinstance(ictype, bool) or ictype not in INDEX_COMPONENTS:
            raise MeshError("sparse indices must be unsigned", (*loc, "sparse", "indices"))
        idx = self._read(
            ind.get("bufferView"),
            whole(ind.get("byteOffset", 0), (*loc, "sparse", "indices", "byteOffset")),
            ictype,
            1,
            n,
            (*loc, "sparse", "indices"),
        )
        vals = as_object(sparse.get("values"), (*loc, "sparse", "values"))
        values = self._read(
            vals.get("bufferView"),
            whole(vals.get("byteOffset", 0), (*loc, "sparse", "values", "byteOffset")),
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
        for i, img in enumerate(self.items("images")):
            img = as_object(img, self.loc("images", i))
            if "bufferView" in img:
                view, _ = self.buffer_view(img["bufferView"])
                out.append(bytes(view))
            elif isinstance(img.get("uri"), str) and img["uri"].startswith("data:"):
                out.append(decode_data_uri(img["uri"], f"images[{i}]"))
            elif "uri" in img and self.resolver is not None:
                out.append(self.resolver(img["uri"]))
            else:
                out.append(b"")
        return tuple(out)
