"""Where meshes come from outside a request: the command line's files, base64 text, and the
automatic framing of a loaded mesh."""

from __future__ import annotations

import base64
import binascii
import json
from collections.abc import Callable
from pathlib import Path

from renderer.errors import MeshError
from renderer.gltf import GLB_MAGIC, Gltf, GltfOptions
from renderer.mesh import Mesh, MeshLimits


def decode_base64(text: str, loc: tuple[str | int, ...]) -> bytes:
    try:
        return base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError):
        raise MeshError("is not valid base64", loc) from None


def folder_resolver(folder: Path) -> Callable[[str], bytes]:
    """The reader of a model's own files: relative names inside `folder` only (no scheme, no
    absolute path, no `..` out of it, no link that resolves outside). The in-process render and
    `toonlit render --server`, which inlines them before sending, share it."""
    root = folder.resolve()

    def resolver(uri: str) -> bytes:
        from urllib.parse import unquote, urlparse

        if urlparse(uri).scheme:
            raise MeshError(
                f"URI {uri!r} refused: only relative file names and data: URIs", ("mesh", "file")
            )
        target = (root / unquote(uri)).resolve()
        if not target.is_relative_to(root):
            raise MeshError(f"URI {uri!r} points outside the model's folder", ("mesh", "file"))
        if not target.is_file():
            raise MeshError(f"{uri!r} next to the model is not a regular file", ("mesh", "file"))
        try:
            return target.read_bytes()
        except OSError as e:
            raise MeshError(
                f"cannot read {uri!r} next to the model: {e.strerror}", ("mesh", "file")
            ) from None

    return resolver


def open_file(path: str, *, limits: MeshLimits | None = None) -> Gltf:
    """The command line's `mesh.file` opened (renderer.gltf.open_gltf), its own files read by
    folder_resolver; only a regular file is read (a FIFO or a device would block the read,
    or never end)."""
    from renderer.gltf import open_gltf, parse_glb

    p = Path(path)
    if not p.is_file():
        raise MeshError(f"{path} is not a regular file", ("mesh", "file"))
    try:
        data = p.read_bytes()
    except OSError as e:
        raise MeshError(f"cannot read {path}: {e.strerror}", ("mesh", "file")) from None
    resolver = folder_resolver(p.parent)
    if data[:4] == GLB_MAGIC:
        doc, binary = parse_glb(data)
        return open_gltf(doc, binary, resolver=resolver, limits=limits, source="file")
    try:
        doc = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise MeshError(f"{path} is neither GLB nor glTF JSON: {e}", ("mesh", "file")) from None
    return open_gltf(doc, resolver=resolver, limits=limits, source="file")


def load_file(
    path: str, *, limits: MeshLimits | None = None, options: GltfOptions | None = None
) -> Mesh:
    """The command line's `mesh.file`: a .glb or .gltf on disk, whose own relative files
    (buffers, images) are read from beside it."""
    from renderer.gltf import place

    return place(open_file(path, limits=limits), limits, options or GltfOptions())
