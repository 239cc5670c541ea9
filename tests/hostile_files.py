"""Crafted hostile files, made in memory: each is small and claims big (issue 23's audit)."""

from __future__ import annotations

import base64
import io
import struct
from typing import Any

import numpy as np

from tests.gltf_builder import TRI, Builder


def meshopt_view(
    b: Builder, rows: np.ndarray, encoded: bytes | None = None, **extension: Any
) -> int:
    """A buffer view of `rows` (count x stride bytes) stored EXT_meshopt_compression-encoded
    (ATTRIBUTES mode; `encoded` replaces the encoder's stream, e.g. a mutated one)."""
    import meshoptimizer

    count, stride = rows.shape[0], rows.nbytes // rows.shape[0]
    if encoded is None:
        encoded = bytes(meshoptimizer.encode_vertex_buffer(rows, count, stride))
    src = b.view(encoded)
    view = b.doc["bufferViews"][src]
    view["extensions"] = {
        "EXT_meshopt_compression": {
            "buffer": 0,
            "byteOffset": view["byteOffset"],
            "byteLength": len(encoded),
            "byteStride": stride,
            "count": count,
            "mode": "ATTRIBUTES",
            **extension,
        }
    }
    view.update(byteLength=count * stride, byteStride=stride)
    return src


def meshopt_quaternion_at_stride_4(count: int = 63) -> bytes:
    """POSITION (quantised: byte VEC3, 4 bytes a vertex) read from an EXT_meshopt_compression
    view with the QUATERNION filter at byteStride 4 (the filter needs 8: the decoder wrote
    count x 8 bytes into count x 4 and corrupted the heap)."""
    b = Builder()
    src = meshopt_view(b, np.zeros((count, 4), np.uint8), filter="QUATERNION")
    b.doc["accessors"].append(
        {
            "bufferView": src,
            "componentType": 5120,
            "count": count,
            "type": "VEC3",
            "normalized": True,
        }
    )
    b.mesh([{"attributes": {"POSITION": len(b.doc["accessors"]) - 1}}])
    b.doc["extensionsUsed"] = ["EXT_meshopt_compression", "KHR_mesh_quantization"]
    return b.glb()


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        byte = n & 0x7F
        n >>= 7
        out.append(byte | (0x80 if n else 0))
        if not n:
            return bytes(out)


def draco_claiming(points: int, *, point_cloud: bool) -> bytes:
    """A GLB whose accessors say 3 vertices, with a Draco stream whose header claims `points`
    (a point cloud's fixed-width count, or a sequential mesh's varints)."""
    if point_cloud:
        stream = b"DRACO" + bytes([2, 3, 0, 1, 0, 0]) + struct.pack("<I", points) + b"\0" * 64
    else:
        stream = b"DRACO" + bytes([2, 2, 1, 0, 0, 0]) + _varint(1) + _varint(points) + b"\0" * 64
    b = Builder()
    view = b.view(stream)
    b.doc["accessors"] = [
        {"componentType": 5126, "count": 3, "type": "VEC3"},
        {"componentType": 5125, "count": 3, "type": "SCALAR"},
    ]
    b.mesh(
        [
            {
                "attributes": {"POSITION": 0},
                "indices": 1,
                "extensions": {
                    "KHR_draco_mesh_compression": {
                        "bufferView": view,
                        "attributes": {"POSITION": 0},
                    }
                },
            }
        ]
    )
    b.doc["extensionsUsed"] = b.doc["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    return b.glb()


def weight_channels(channels: int = 32, elements: int = 12_000_000) -> bytes:
    """`channels` weight channels whose output accessor claims `elements` with no data, for a
    mesh of 2 morph targets."""
    b = Builder()
    pos = b.accessor(TRI)
    delta = b.accessor(np.zeros((3, 3), np.float32))
    b.mesh([{"attributes": {"POSITION": pos}, "targets": [{"POSITION": delta}] * 2}])
    times = b.accessor(np.array([0.0, 1.0], np.float32))
    b.doc["accessors"].append({"componentType": 5126, "count": elements, "type": "SCALAR"})
    out = len(b.doc["accessors"]) - 1
    b.doc["animations"] = [
        {
            "samplers": [{"input": times, "output": out}],
            "channels": [
                {"sampler": 0, "target": {"node": 0, "path": "weights"}} for _ in range(channels)
            ],
        }
    ]
    return b.glb()


def inverse_bind_matrices(count: int = 12_000_000) -> bytes:
    """A skin of 2 joints whose inverseBindMatrices claim `count` MAT4 with no data."""
    b = Builder()
    pos = b.accessor(TRI)
    joints = b.accessor(np.zeros((3, 4), np.uint8))
    weights = b.accessor(np.tile(np.array([[1, 0, 0, 0]], np.float32), (3, 1)))
    b.mesh(
        [{"attributes": {"POSITION": pos, "JOINTS_0": joints, "WEIGHTS_0": weights}}],
        node={"skin": 0},
    )
    b.doc["accessors"].append({"componentType": 5126, "count": count, "type": "MAT4"})
    b.doc["nodes"] += [{}, {}]
    b.doc["skins"] = [{"joints": [1, 2], "inverseBindMatrices": len(b.doc["accessors"]) - 1}]
    return b.glb()


def webp(side: int) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGBA", (side, side), (200, 120, 40, 255)).save(buf, "WEBP", lossless=True)
    return buf.getvalue()


def one_image_many_entries(entries: int = 16, side: int = 4096) -> bytes:
    """`entries` materials, each textured by its own image entry, all of one small WebP of
    side x side."""
    b = Builder()
    data = webp(side)
    view = b.view(data)
    pos = b.accessor(TRI)
    uv = b.accessor(np.array([[0, 0], [1, 0], [0, 1]], np.float32))
    b.doc["images"] = [{"bufferView": view, "mimeType": "image/webp"} for _ in range(entries)]
    b.doc["textures"] = [
        {"extensions": {"EXT_texture_webp": {"source": i}}} for i in range(entries)
    ]
    b.doc["materials"] = [
        {"pbrMetallicRoughness": {"baseColorTexture": {"index": i}}} for i in range(entries)
    ]
    b.mesh(
        [{"attributes": {"POSITION": pos, "TEXCOORD_0": uv}, "material": i} for i in range(entries)]
    )
    b.doc["extensionsUsed"] = ["EXT_texture_webp"]
    return b.glb()


def progressive_jpeg(side: int, scans: int) -> bytes:
    """A progressive JPEG of one colour whose last scan repeats until there are `scans`: a
    decoder goes over every pixel again for every scan (about 24 s for 1,000 at 4096x4096)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGB", (side, side), (120, 80, 40)).save(buf, "JPEG", progressive=True, quality=90)
    data = buf.getvalue()
    at, head_end, segments = 2, 0, []
    while data[at + 1] != 0xD9:
        marker = data[at + 1]
        (length,) = struct.unpack(">H", data[at + 2 : at + 4])
        if marker == 0xDA:  # a scan: its header, then entropy-coded data up to the next marker
            end = at + 2 + length
            while True:
                end = data.index(b"\xff", end)
                if data[end + 1] == 0 or 0xD0 <= data[end + 1] <= 0xD7:
                    end += 2
                    continue
                break
            segments.append(data[at:end])
            at = end
        else:
            if not segments:
                head_end = at + 2 + length
            else:
                segments.append(data[at : at + 2 + length])
            at += 2 + length
    body = b"".join(segments) + segments[-1] * (scans - len(segments))
    return data[:head_end] + body + b"\xff\xd9"


def morph_targets_over_meshopt(vertices: int, targets: int) -> bytes:
    """POSITION of `vertices` constant vertices stored meshopt-encoded (a few KB), and
    `targets` morph targets of that count with no data, all weighted 1: each target read is
    vertices x 3 numbers."""
    b = Builder()
    src = meshopt_view(b, np.zeros((vertices, 3), np.float32))
    b.doc["accessors"].append(
        {"bufferView": src, "componentType": 5126, "count": vertices, "type": "VEC3"}
    )
    pos = len(b.doc["accessors"]) - 1
    b.doc["accessors"].append({"componentType": 5126, "count": vertices, "type": "VEC3"})
    delta = len(b.doc["accessors"]) - 1
    b.doc["meshes"].append(
        {
            "primitives": [
                {"attributes": {"POSITION": pos}, "targets": [{"POSITION": delta}] * targets}
            ],
            "weights": [1.0] * targets,
        }
    )
    b.doc["nodes"].append({"mesh": 0})
    b.doc["scenes"][0]["nodes"].append(0)
    b.doc["extensionsUsed"] = ["EXT_meshopt_compression"]
    return b.glb()


def texture_scene(image: bytes, **extra: Any) -> dict[str, Any]:
    """A small scene that samples `image` as its texture."""
    return {
        "mesh": {"builtin": "cube"},
        "image": {"width": 16, "height": 16},
        "textures": [{"png": base64.b64encode(image).decode()}],
        "texgens": [{"source": "uv0"}],
        **extra,
    }


# ------------------------------------------------------------------ the third audit (issue 34)


def pose_bomb(vertices: int) -> bytes:
    """`vertices` positions, zero but one (a sparse accessor with no buffer view: glTF fills
    it with zeros, so the file stays about 1 KB), under a node one clip turns: every animation
    time places the whole model again."""
    b = Builder()
    vertices -= vertices % 3
    index = b.view(np.array([1], np.uint32).tobytes())
    value = b.view(np.array([[1.0, 1.0, 0.0]], np.float32).tobytes())
    b.doc["accessors"].append(
        {
            "componentType": 5126,
            "count": vertices,
            "type": "VEC3",
            "min": [0, 0, 0],
            "max": [1, 1, 0],
            "sparse": {
                "count": 1,
                "indices": {"bufferView": index, "componentType": 5125},
                "values": {"bufferView": value},
            },
        }
    )
    node = b.mesh([{"attributes": {"POSITION": 0}}])
    t = b.accessor(np.array([0.0, 1.0], np.float32), min=[0.0], max=[1.0])
    r = b.accessor(np.array([[0, 0, 0, 1], [0, 0.7071068, 0, 0.7071068]], np.float32))
    b.doc["animations"] = [
        {
            "channels": [{"sampler": 0, "target": {"node": node, "path": "rotation"}}],
            "samplers": [{"input": t, "output": r}],
        }
    ]
    return b.glb()


def png_rgba(side: int, alpha: int = 128) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGBA", (side, side), (200, 120, 40, alpha)).save(buf, "PNG")
    return buf.getvalue()


def sampler_fan_out(side: int = 512) -> bytes:
    """One translucent image behind every sampler combination (3 wrapS x 3 wrapT x 2
    magFilter x 6 minFilter = 108), each an OPAQUE material on a primitive of its own: a
    Texture per combination once copied the image for each (to set its alpha) and uploaded
    each copy."""
    b = Builder()
    view = b.view(png_rgba(side))
    pos = b.accessor(TRI)
    uv = b.accessor(np.array([[0, 0], [1, 0], [0, 1]], np.float32))
    b.doc["images"] = [{"bufferView": view, "mimeType": "image/png"}]
    b.doc["samplers"] = [
        {"wrapS": ws, "wrapT": wt, "magFilter": mag, "minFilter": mn}
        for ws in (33071, 33648, 10497)
        for wt in (33071, 33648, 10497)
        for mag in (9728, 9729)
        for mn in (9728, 9729, 9984, 9985, 9986, 9987)
    ]
    n = len(b.doc["samplers"])
    b.doc["textures"] = [{"source": 0, "sampler": i} for i in range(n)]
    b.doc["materials"] = [
        {"alphaMode": "OPAQUE", "pbrMetallicRoughness": {"baseColorTexture": {"index": i}}}
        for i in range(n)
    ]
    b.mesh([{"attributes": {"POSITION": pos, "TEXCOORD_0": uv}, "material": i} for i in range(n)])
    return b.glb()


def odd_codes(sampler: dict[str, Any] | None = None, path: Any = "rotation") -> bytes:
    """A textured triangle whose sampler and animation target carry the given values (lists
    and objects where glTF has numbers and names)."""
    b = Builder()
    view = b.view(png_rgba(4))
    pos = b.accessor(TRI)
    uv = b.accessor(np.array([[0, 0], [1, 0], [0, 1]], np.float32))
    b.doc["images"] = [{"bufferView": view, "mimeType": "image/png"}]
    b.doc["samplers"] = [sampler or {}]
    b.doc["textures"] = [{"source": 0, "sampler": 0}]
    b.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    node = b.mesh([{"attributes": {"POSITION": pos, "TEXCOORD_0": uv}, "material": 0}])
    t = b.accessor(np.array([0.0, 1.0], np.float32), min=[0.0], max=[1.0])
    r = b.accessor(np.array([[0, 0, 0, 1], [0, 0.7071068, 0, 0.7071068]], np.float32))
    b.doc["animations"] = [
        {
            "channels": [{"sampler": 0, "target": {"node": node, "path": path}}],
            "samplers": [{"input": t, "output": r}],
        }
    ]
    return b.glb()
