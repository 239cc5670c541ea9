"""A `.gltf` and the files it names (Blender's "glTF Separate": the JSON, a `.bin`, its images),
sent as parts of one request or as one zip, packed into a GLB in memory, so that the rest of the
service (limits, entity tags, the model store) sees the one form it knows.

Only the files sent are read, by the names the parts carry: a URI is looked up among them
(percent-decoded, `./` dropped), never opened as a path or fetched; `data:` URIs stay as they
are. A URI with no such part is a 422 naming its field."""

from __future__ import annotations

import io
import json
import struct
import zipfile
from typing import Any
from urllib.parse import unquote

from renderer.errors import LimitError, MeshError

MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".webp": "image/webp"}
MAX_ZIP_MEMBERS = 256


def _key(uri: str) -> str:
    name = unquote(uri).replace("\\", "/")
    while name.startswith("./"):
        name = name[2:]
    return name


def pack_gltf(text: bytes, files: dict[str, bytes]) -> bytes:
    """The GLB of a .gltf document whose external buffers and images are among `files`
    (name -> bytes, the names as the parts or zip members carry them)."""
    try:
        doc = json.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise MeshError(f"the .gltf is not valid JSON: {e}") from None
    if not isinstance(doc, dict):
        raise MeshError("the .gltf is not a JSON object")
    by_name = {_key(k): v for k, v in files.items()}
    blob = bytearray()

    def take(uri: Any, loc: tuple[str | int, ...]) -> bytes:
        if not isinstance(uri, str):
            raise MeshError("must be a string", loc)
        data = by_name.get(_key(uri))
        if data is None:
            sent = ", ".join(sorted(by_name)[:20]) or "none"
            raise MeshError(
                f"names {uri!r}, which the request did not send (its files: {sent}); send it "
                "as a part whose filename is that URI, or zip the folder",
                loc,
            )
        return data

    def append(data: bytes) -> int:
        while len(blob) % 4:
            blob.append(0)
        at = len(blob)
        blob.extend(data)
        return at

    buffers = doc.get("buffers", [])
    if not isinstance(buffers, list):
        raise MeshError("must be an array", ("mesh", "buffers"))
    starts: list[int] = []
    for i, buf in enumerate(buffers):
        if not isinstance(buf, dict):
            raise MeshError("must be an object", ("mesh", "buffers", i))
        uri = buf.get("uri")
        if isinstance(uri, str) and uri.startswith("data:"):
            starts.append(-1)  # kept embedded: the loader decodes it
            continue
        starts.append(append(take(uri, ("mesh", "buffers", i, "uri"))))
    views = doc.get("bufferViews", [])
    if isinstance(views, list):
        for view in views:
            if isinstance(view, dict) and isinstance(view.get("buffer"), int):
                b = view["buffer"]
                if 0 <= b < len(starts) and starts[b] >= 0:
                    view["byteOffset"] = int(view.get("byteOffset", 0)) + starts[b]
                    view["buffer"] = 0
    images = doc.get("images", [])
    if isinstance(images, list):
        for i, image in enumerate(images):
            if not isinstance(image, dict) or "uri" not in image:
                continue
            uri = image["uri"]
            if isinstance(uri, str) and uri.startswith("data:"):
                continue
            data = take(uri, ("mesh", "images", i, "uri"))
            if not isinstance(views, list):
                views = doc["bufferViews"] = []
            views.append({"buffer": 0, "byteOffset": append(data), "byteLength": len(data)})
            image["bufferView"] = len(views) - 1
            suffix = "." + _key(uri).rsplit(".", 1)[-1].lower() if "." in uri else ""
            image.setdefault("mimeType", MIME.get(suffix, "image/png"))
            del image["uri"]
            doc["bufferViews"] = views
    # one binary buffer for all the external ones; embedded (data:) buffers keep their indices
    kept = [b for b, s in zip(buffers, starts, strict=True) if s < 0]
    if kept and blob:
        raise MeshError(
            "mixes data: buffers with external ones; pack it as a .glb instead",
            ("mesh", "buffers"),
        )
    if blob:
        doc["buffers"] = [{"byteLength": len(blob)}]
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js
    if blob:
        blob.extend(b"\0" * (-len(blob) % 4))
        body += struct.pack("<II", len(blob), 0x004E4942) + bytes(blob)
    return b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body


def unzip_model(data: bytes, limit: int) -> bytes:
    """A zip of one .gltf (or .glb) and its files, as a GLB; members are read up to `limit`
    bytes in all (a zip bomb is a 413 naming the mesh)."""
    try:
        z = zipfile.ZipFile(io.BytesIO(data))
    except zipfile.BadZipFile as e:
        raise MeshError(f"is not a zip: {e}") from None
    infos = [i for i in z.infolist() if not i.is_dir()]
    if len(infos) > MAX_ZIP_MEMBERS:
        raise LimitError(("mesh",), f"the zip has {len(infos)} files; at most {MAX_ZIP_MEMBERS}")
    total = sum(i.file_size for i in infos)
    if total > limit:
        raise LimitError(
            ("mesh",), f"the zip unpacks to {total:,} bytes, past the body limit of {limit:,}"
        )
    models = [i for i in infos if i.filename.lower().endswith((".gltf", ".glb"))]
    if len(models) != 1:
        names = ", ".join(i.filename for i in models) or "none"
        raise MeshError(f"a model zip holds one .gltf or .glb; this one holds {names}")
    model = models[0]
    if model.filename.lower().endswith(".glb"):
        return z.read(model)
    folder = model.filename.rsplit("/", 1)[0] + "/" if "/" in model.filename else ""
    files = {
        i.filename[len(folder) :]: z.read(i)
        for i in infos
        if i is not model and i.filename.startswith(folder)
    }
    return pack_gltf(z.read(model), files)
