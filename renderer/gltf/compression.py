"""Compressed geometry: KHR_draco_mesh_compression (per primitive, through DracoPy) and
EXT_meshopt_compression (per buffer view, through the meshoptimizer wrapper).

Both decoders are maintained libraries; what is ours is the bounds. Every size a stream would
decode to is checked against the accessor counts and the mesh limits before the decoder runs, and
the decoded sizes are checked against the accessors after it: a stream that claims more vertices
than the accessor (or the limits) allow is a 422 naming the field, never an allocation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.errors import MeshError

Loc = tuple[str | int, ...]

DRACO = "KHR_draco_mesh_compression"
MESHOPT = "EXT_meshopt_compression"
# the EXT_meshopt_compression fallback marker some writers use (its KHR twin is the same format)
MESHOPT_NAMES = (MESHOPT, "KHR_meshopt_compression")
_MESHOPT_FILTERS = ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL")
# EXT_meshopt_compression's filter section: OCTAHEDRAL stores 4 or 8 bytes a vector,
# QUATERNION 8, EXPONENTIAL any multiple of 4 (checked with the mode's stride)
_FILTER_STRIDES = {"OCTAHEDRAL": (4, 8), "QUATERNION": (8,)}


def draco_available() -> bool:
    try:
        import DracoPy  # noqa: F401
    except ImportError:
        return False
    return True


def meshopt_available() -> bool:
    try:
        import meshoptimizer  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass(frozen=True)
class DracoMesh:
    """A decoded Draco stream as plain arrays (what crosses back from the sandbox)."""

    points: NDArray[Any]
    faces: NDArray[Any] | None
    attributes: dict[int, NDArray[Any]]  # by unique id, each (count, components)


@dataclass(frozen=True)
class DracoHeader:
    """What a Draco stream says of itself before any decoding (Draco bitstream spec 2.2,
    DracoHeader and the connectivity header that follows it)."""

    point_cloud: bool
    faces: int | None  # None where the header is not read this far (metadata, older versions)
    points: int | None  # the sequential method's point count
    encoded_vertices: int | None  # edgebreaker's vertex count: decoded points are at least this


def _varint(data: bytes, at: int) -> tuple[int, int]:
    """A varUI32 (LEB128) at `at`: its value and the offset after it."""
    value = shift = 0
    for k in range(5):
        if at + k >= len(data):
            raise ValueError("truncated")
        byte = data[at + k]
        value |= (byte & 0x7F) << shift
        if not byte & 0x80:
            return value, at + k + 1
        shift += 7
    raise ValueError("varint longer than 5 bytes")


def draco_header(data: bytes, loc: Loc) -> DracoHeader:
    """The header's counts, read before the decoder runs so that a stream claiming more than
    its accessors is refused without an allocation (a 600-byte stream claiming 60M points
    took 13.7 s and 2.1 GiB to decode before it could be refused)."""
    if not data.startswith(b"DRACO"):
        raise MeshError(f"{DRACO} data is not a Draco stream (no 'DRACO' magic)", loc)
    if len(data) < 11:
        raise MeshError(f"{DRACO} stream is shorter than its header", loc)
    major, minor, encoder_type, method = data[5], data[6], data[7], data[8]
    flags = int.from_bytes(data[9:11], "little")
    if encoder_type == 0:
        return DracoHeader(True, None, None, None)
    if encoder_type != 1:
        raise MeshError(f"{DRACO} stream has unknown encoder type {encoder_type}", loc)
    if flags & 0x8000 or (major, minor) < (2, 2):
        # metadata comes first, or fixed-width counts: the sandbox's limits bound the decode
        return DracoHeader(False, None, None, None)
    try:
        if method == 0:  # sequential: num_faces, num_points
            faces, at = _varint(data, 11)
            points, _ = _varint(data, at)
            return DracoHeader(False, faces, points, None)
        if method == 1:  # edgebreaker: traversal type, num_encoded_vertices, num_faces
            vertices, at = _varint(data, 12)
            faces, _ = _varint(data, at)
            return DracoHeader(False, faces, None, vertices)
    except ValueError:
        raise MeshError(f"{DRACO} stream's header is truncated", loc) from None
    raise MeshError(f"{DRACO} stream has unknown encoder method {method}", loc)


def draco_arrays(data: bytes, loc: Loc) -> DracoMesh:
    """DracoPy's decode as plain arrays (run in the sandbox: renderer.sandbox)."""
    import DracoPy

    try:
        mesh = DracoPy.decode(data)
        points = np.asarray(mesh.points)
        faces = getattr(mesh, "faces", None)
        attrs = {}
        for attr in getattr(mesh, "attributes", None) or []:
            values = np.asarray(attr["data"])
            attrs[int(attr["unique_id"])] = values.reshape(values.shape[0], -1)
        return DracoMesh(
            points.reshape(points.shape[0], -1) if points.ndim else points.reshape(0, 3),
            None if faces is None else np.asarray(faces, dtype=np.int64).reshape(-1),
            attrs,
        )
    except MemoryError:
        raise
    except Exception as e:  # the decoder's own errors: FileTypeException, ValueError, ...
        raise MeshError(f"{DRACO} data cannot be decoded: {e}", loc) from None


def decode_draco(
    data: bytes, *, points: int, indices: int | None, loc: Loc
) -> tuple[DracoMesh, NDArray[np.int64]]:
    """Decodes a Draco mesh whose glTF accessors say `points` vertices and `indices` indices
    (both already checked against the limits and charged to the request's budget). The header
    is held to them first; the decode runs in the sandbox. Returns the mesh and its indices."""
    from renderer import budget, sandbox

    try:
        import DracoPy  # noqa: F401
    except ImportError:
        raise MeshError(
            f"{DRACO} needs the DracoPy package, which is not installed here", loc
        ) from None
    head = draco_header(data, loc)
    if head.point_cloud:
        raise MeshError(f"{DRACO} stream is a point cloud: toonlit draws triangles", loc)
    if head.points is not None and head.points != points:
        raise MeshError(
            f"{DRACO} stream's header says {head.points:,} points but the POSITION accessor "
            f"says {points}",
            loc,
        )
    if head.encoded_vertices is not None and head.encoded_vertices > points:
        raise MeshError(
            f"{DRACO} stream's header says {head.encoded_vertices:,} vertices but the "
            f"POSITION accessor says {points}",
            loc,
        )
    if head.faces is not None:
        if indices is not None and head.faces * 3 != indices:
            raise MeshError(
                f"{DRACO} stream's header says {head.faces:,} faces but the indices accessor "
                f"says {indices} indices",
                loc,
            )
        if indices is None:
            # no accessor bounds the faces: the request's budget does, before the decode
            budget.current().charge(head.faces * 24, loc, f"{DRACO} stream's faces")
    mesh = sandbox.call(draco_arrays, data, loc, loc=loc, what=f"decoding {DRACO}")
    got = int(mesh.points.shape[0])
    if got != points:
        raise MeshError(
            f"{DRACO} stream decodes to {got} vertices but the POSITION accessor says {points}",
            loc,
        )
    if mesh.faces is None:
        raise MeshError(f"{DRACO} stream is a point cloud: toonlit draws triangles", loc)
    idx = mesh.faces
    if indices is not None and idx.size != indices:
        raise MeshError(
            f"{DRACO} stream decodes to {idx.size} indices but the indices accessor says {indices}",
            loc,
        )
    if idx.size and (idx.min() < 0 or idx.max() >= got):
        raise MeshError(f"{DRACO} stream holds an index beyond its {got} vertices", loc)
    return mesh, idx


def draco_attribute(mesh: DracoMesh, unique_id: Any, loc: Loc) -> NDArray[Any]:
    if isinstance(unique_id, int) and not isinstance(unique_id, bool):
        data = mesh.attributes.get(unique_id)
        if data is not None:
            return data
    raise MeshError(f"the Draco stream has no attribute with id {unique_id!r}", loc)


def decode_meshopt(ext: dict[str, Any], source: bytes, *, max_count: int, loc: Loc) -> bytes:
    """One EXT_meshopt_compression buffer view, decoded to `count * byteStride` bytes after
    both are checked (count within the limits, stride as the extension allows)."""
    from renderer.gltf.container import whole

    try:
        import meshoptimizer
    except ImportError:
        raise MeshError(
            f"{MESHOPT} needs the meshoptimizer package, which is not installed here", loc
        ) from None
    mode = ext.get("mode")
    if mode not in ("ATTRIBUTES", "TRIANGLES", "INDICES"):
        raise MeshError(
            f"mode must be ATTRIBUTES, TRIANGLES or INDICES, not {mode!r}", (*loc, "mode")
        )
    count = whole(ext.get("count"), (*loc, "count"), lo=1, hi=max_count)
    if mode == "ATTRIBUTES":
        stride = whole(ext.get("byteStride"), (*loc, "byteStride"), lo=4, hi=256)
        if stride % 4:
            raise MeshError(
                f"must be a multiple of 4 for ATTRIBUTES, not {stride}", (*loc, "byteStride")
            )
    else:
        given = ext.get("byteStride")
        if given not in (2, 4) or isinstance(given, bool):
            raise MeshError(f"must be 2 or 4 for {mode}, not {given!r}", (*loc, "byteStride"))
        stride = int(given)
    filt = ext.get("filter", "NONE")
    if filt not in _MESHOPT_FILTERS:
        raise MeshError(f"unknown filter {filt!r}", (*loc, "filter"))
    # each filter's strides, as the extension requires them: the decoders trust them and
    # write count x 8 bytes for QUATERNION whatever the stride (at stride 4 that corrupted the
    # heap and killed the server)
    allowed = _FILTER_STRIDES.get(filt)
    if mode != "ATTRIBUTES" and filt != "NONE":
        raise MeshError(f"must be NONE for mode {mode}, not {filt}", (*loc, "filter"))
    if allowed is not None and stride not in allowed:
        raise MeshError(
            f"the {filt} filter needs byteStride {' or '.join(map(str, allowed))}, not {stride}",
            (*loc, "byteStride"),
        )
    size = count * stride
    try:
        if mode == "ATTRIBUTES":
            # the wrapper's default mode sizes its output count x stride; its dtype= mode
            # allocates count elements only and would let the decoder write past them
            out = meshoptimizer.decode_vertex_buffer(count, stride, source)
            raw = np.ascontiguousarray(out).view(np.uint8).reshape(-1)
            if filt != "NONE":
                fn = {
                    "OCTAHEDRAL": meshoptimizer.decode_filter_oct,
                    "QUATERNION": meshoptimizer.decode_filter_quat,
                    "EXPONENTIAL": meshoptimizer.decode_filter_exp,
                }[filt]
                raw = np.ascontiguousarray(fn(raw, count, stride)).view(np.uint8).reshape(-1)
        else:
            # the index decoders write count x stride bytes into a uint32 array of count
            decode = (
                meshoptimizer.decode_index_buffer
                if mode == "TRIANGLES"
                else meshoptimizer.decode_index_sequence
            )
            out = decode(count, stride, source)
            raw = np.ascontiguousarray(out).view(np.uint8).reshape(-1)[:size]
    except Exception as e:  # the decoder refuses malformed or truncated streams
        raise MeshError(f"{MESHOPT} data cannot be decoded: {e}", loc) from None
    blob = raw.tobytes()
    if len(blob) != size:
        raise MeshError(
            f"{MESHOPT} stream decodes to {len(blob)} bytes, not count x byteStride = {size}",
            loc,
        )
    return blob
