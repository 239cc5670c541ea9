"""Builds small glTF documents in memory for the loader's tests."""

from __future__ import annotations

import base64
import json
import struct
from typing import Any

import numpy as np

CTYPE = {
    np.dtype(np.float32): 5126,
    np.dtype(np.uint8): 5121,
    np.dtype(np.uint16): 5123,
    np.dtype(np.uint32): 5125,
    np.dtype(np.int8): 5120,
    np.dtype(np.int16): 5122,
}
TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}


class Builder:
    def __init__(self) -> None:
        self.blob = bytearray()
        self.doc: dict[str, Any] = {
            "asset": {"version": "2.0"},
            "bufferViews": [],
            "accessors": [],
            "meshes": [],
            "nodes": [],
            "scenes": [{"nodes": []}],
            "scene": 0,
        }

    def view(self, data: bytes) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        self.doc["bufferViews"].append(
            {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        )
        self.blob += data
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, arr: np.ndarray, normalized: bool = False, **extra: Any) -> int:
        arr = np.ascontiguousarray(arr)
        ncomp = 1 if arr.ndim == 1 else arr.shape[1]
        acc = {
            "bufferView": self.view(arr.tobytes()),
            "componentType": CTYPE[arr.dtype],
            "count": arr.shape[0],
            "type": TYPES[ncomp],
            **extra,
        }
        if normalized:
            acc["normalized"] = True
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def mesh(self, primitives: list[dict[str, Any]], node: dict[str, Any] | None = None) -> int:
        self.doc["meshes"].append({"primitives": primitives})
        self.doc["nodes"].append({"mesh": len(self.doc["meshes"]) - 1, **(node or {})})
        self.doc["scenes"][0]["nodes"].append(len(self.doc["nodes"]) - 1)
        return len(self.doc["nodes"]) - 1

    def gltf(self) -> dict[str, Any]:
        doc = json.loads(json.dumps(self.doc))
        uri = "data:application/octet-stream;base64," + base64.b64encode(bytes(self.blob)).decode()
        doc["buffers"] = [{"byteLength": len(self.blob), "uri": uri}]
        return doc

    def glb(self, buffer_uri: str | None = None) -> bytes:
        doc = json.loads(json.dumps(self.doc))
        doc["buffers"] = [{"byteLength": len(self.blob)}]
        if buffer_uri is not None:
            doc["buffers"][0]["uri"] = buffer_uri
        return pack_glb(doc, bytes(self.blob))


def pack_glb(doc: dict[str, Any], blob: bytes) -> bytes:
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    blob = blob + b"\0" * (-len(blob) % 4)
    body = (
        struct.pack("<II", len(js), 0x4E4F534A)
        + js
        + struct.pack("<II", len(blob), 0x004E4942)
        + blob
    )
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


TRI = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float32)


def spec_rotation(q: Any) -> np.ndarray:
    """The rotation of unit quaternion (x, y, z, w), as glTF defines it (section 3.5.2), by
    rotating each basis vector: v' = v + 2w (u x v) + 2 u x (u x v)."""
    u, w = np.asarray(q[:3], float), float(q[3])
    cols = []
    for v in np.eye(3):
        c = np.cross(u, v)
        cols.append(v + 2 * w * c + 2 * np.cross(u, c))
    return np.stack(cols, axis=1)
