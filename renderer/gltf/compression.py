"""Compressed geometry: KHR_draco_mesh_compression (per primitive, through DracoPy) and
EXT_meshopt_compression (per buffer view, through the meshoptimizer wrapper).

Both decoders are maintained libraries; what is ours is the bounds. Every size a stream would
decode to is checked against the accessor counts and the mesh limits before the decoder runs, and
the decoded sizes are checked against the accessors after it: a stream that claims more vertices
than the accessor (or the limits) allow is a 422 naming the field, never an allocation.
"""

from __future__ import annotations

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


def decode_draco(
    data: bytes, *, points: int, indices: int | None, loc: Loc
) -> tuple[Any, NDArray[np.int64]]:
    """Decodes a Draco mesh whose glTF accessors say `points` vertices and `indices` indices
    (both already checked against the limits). Returns the decoded mesh and its indices."""
    try:
        import DracoPy
    except ImportError:
        raise MeshError(
            f"{DRACO} needs the DracoPy package, which is not installed here", loc
        ) from None
    if not data.startswith(b"DRACO"):
        raise MeshError(f"{DRACO} data is not a Draco stream (no 'DRACO' magic)", loc)
    # A Draco stream may expand far past its size (constant data compresses to almost nothing),
    # so its own header cannot bound the work: the bound is the accessors' counts, checked
    # against the limits before this call, and the decoded counts are held to them below.
    try:
        mesh = DracoPy.decode(data)
    except Exception as e:  # the decoder's own errors: FileTypeException, ValueError, ...
        raise MeshError(f"{DRACO} data cannot be decoded: {e}", loc) from None
    got = int(np.asarray(mesh.points).shape[0])
    if got != points:
        raise MeshError(
            f"{DRACO} stream decodes to {got} vertices but the POSITION accessor says {points}",
            loc,
        )
    faces = getattr(mesh, "faces", None)
    if faces is None:
        raise MeshError(f"{DRACO} stream is a point cloud: toonlit draws triangles", loc)
    idx = np.asarray(faces, dtype=np.int64).reshape(-1)
    if indices is not None and idx.size != indices:
        raise MeshError(
            f"{DRACO} stream decodes to {idx.size} indices but the indices accessor says {indices}",
            loc,
        )
    if idx.size and (idx.min() < 0 or idx.max() >= got):
        raise MeshError(f"{DRACO} stream holds an index beyond its {got} vertices", loc)
    return mesh, idx


def draco_attribute(mesh: Any, unique_id: int, loc: Loc) -> NDArray[Any]:
    for attr in mesh.attributes:
        if attr.get("unique_id") == unique_id:
            data = np.asarray(attr["data"])
            return data.reshape(data.shape[0], -1)
    raise MeshError(f"the Draco stream has no attribute with id {unique_id}", loc)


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
