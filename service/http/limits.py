"""Reading a request within the service's limits: media types, the body (refused as it passes
the limit), multipart parts, image and dump sizes."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncGenerator
from typing import Any

from fastapi import Request
from starlette.datastructures import FormData, UploadFile
from starlette.formparsers import MultiPartParser

from renderer.gx.evaluate import dump_values
from renderer.scene import Scene as RenderScene
from schemas import scene as doc
from schemas.parse import SceneInvalid, parse_scene
from service.http.errors import Problem
from service.settings import Settings

# past the limit, how much more of a body is read and thrown away, and for how long, so that
# the client reads its 413 (a server that closes with unread bytes makes the kernel reset the
# connection, and Python's urllib then sees "Connection reset by peer" instead of the answer)
DRAIN_BYTES = 64 << 20
DRAIN_SECONDS = 5.0


async def read_body(request: Request, limit: int, timeout: float = 30.0) -> bytes:
    """The body, refused with 413 as soon as it passes the limit (never read whole first) and
    with 408 when it has not arrived within `timeout` seconds."""
    length = request.headers.get("content-length")
    declared = int(length) if length is not None and length.isdigit() else None
    if declared is not None and declared > limit:
        drained = await _drain(request, declared)
        raise _too_large(f"the body has {declared} bytes; the limit is {limit}", drained)
    chunks: list[bytes] = []
    size = 0
    try:
        async with asyncio.timeout(timeout):
            async for chunk in request.stream():
                size += len(chunk)
                if size > limit:
                    break
                chunks.append(chunk)
    except TimeoutError:
        raise Problem(
            408,
            "Request timeout",
            f"the body did not arrive within {timeout:g} s (TOONLIT_BODY_TIMEOUT)",
            headers={"Connection": "close"},
            slug="request-timeout",
        ) from None
    if size > limit:
        drained = await _drain(request, declared)
        raise _too_large(f"the body passed the limit of {limit} bytes", drained)
    return b"".join(chunks)


def _too_large(detail: str, drained: bool) -> Problem:
    # a body read to its end leaves the connection reusable (and its keep-alive timer armed);
    # one that was not is closed after the answer
    headers = {} if drained else {"Connection": "close"}
    return Problem(413, "Body too large", detail, headers=headers, slug="body-too-large")


async def _drain(request: Request, declared: int | None) -> bool:
    """Reads and drops what is left of a refused body, up to DRAIN_BYTES and DRAIN_SECONDS;
    whether it reached the body's end."""
    if declared is not None and declared > DRAIN_BYTES:
        return False  # too much to read for nothing: close instead
    drained = 0
    try:
        async with asyncio.timeout(DRAIN_SECONDS):
            async for chunk in request.stream():
                drained += len(chunk)
                if drained > DRAIN_BYTES:
                    return False
    except (TimeoutError, RuntimeError):  # RuntimeError: the stream was consumed already
        return False
    return True


async def parse_request(request: Request, settings: Settings) -> tuple[doc.Scene, bytes | None]:
    """The scene document and, for multipart requests, the uploaded .glb bytes."""
    data, glb = await read_request(request, settings)
    # validation of a large document takes a while: keep it off the event loop (it touches
    # no GL, so any thread will do)
    return await asyncio.to_thread(parse_scene, data), glb


def media_type(request: Request, allowed: tuple[str, ...], send: str) -> str:
    """The request's media type, one of `allowed`; else a 415 saying what to `send`."""
    ctype = request.headers.get("content-type", "")
    media = ctype.split(";")[0].strip().lower()
    if media not in allowed:
        raise Problem(
            415,
            "Unsupported media type",
            f"Content-Type {ctype or '(none)'!r}: send {send}",
            slug="unsupported-media-type",
        )
    return media


GLTF_TYPES = ("model/gltf+json",)
MESH_TYPES = ("model/gltf-binary", "application/octet-stream", *GLTF_TYPES, "application/zip")


async def mesh_of(form: Any, part: UploadFile, settings: Settings, strict: bool = True) -> bytes:
    """The mesh part as GLB bytes: a .glb as sent; a .gltf (model/gltf+json) packed with the
    other file parts of the form, each named by its filename as the .gltf's URIs name it; a zip
    of a .gltf (or .glb) and its files (renderer.gltf.pack). Nothing else is ever read. Not
    `strict` (POST /v1/models, whose part has no declared type), another type is read as a
    .glb and checked as one."""
    from renderer.errors import MeshError
    from renderer.gltf.pack import pack_gltf, unzip_model

    mtype = (part.content_type or "").lower().split(";")[0].strip()
    name = (part.filename or "").lower()
    if mtype not in MESH_TYPES and strict:
        raise Problem(
            415,
            "Unsupported media type",
            f"the mesh part is {mtype or '(untyped)'}; send model/gltf-binary (a .glb), "
            "model/gltf+json (a .gltf, its files as parts named by their URIs) or "
            "application/zip (a .gltf or .glb with its files)",
            [{"loc": ["mesh"], "msg": "expected model/gltf-binary, model/gltf+json or a zip"}],
            slug="unsupported-media-type",
        )
    data = await part.read()
    try:
        if mtype == "application/zip":
            return await asyncio.to_thread(unzip_model, data, settings.body_limit)
        if mtype in GLTF_TYPES or name.endswith(".gltf"):
            files: dict[str, bytes] = {}
            for key, value in form.multi_items():
                if key in ("scene", "mesh") or not isinstance(value, UploadFile):
                    continue
                if value.filename:
                    files[value.filename] = await value.read()
            return await asyncio.to_thread(pack_gltf, data, files)
    except MeshError as e:
        raise Problem(
            422, "Invalid model", str(e), [{"loc": list(e.loc), "msg": e.msg}], slug="invalid-model"
        ) from None
    return data


async def read_request(
    request: Request, settings: Settings
) -> tuple[bytes | dict[str, Any], bytes | None]:
    """The scene as sent (JSON bytes, or the multipart scene part's object) and, for multipart
    requests, the uploaded .glb bytes; validation is the caller's (parse_scene)."""
    media = media_type(
        request,
        ("application/json", "multipart/form-data"),
        "application/json or multipart/form-data",
    )
    body = await read_body(request, settings.body_limit, settings.body_timeout)
    if media == "application/json":
        return body, None

    form = await parse_form(request, body, settings)
    try:
        scene_part = form.get("scene")
        mesh_part = form.get("mesh")
        if scene_part is None:
            raise Problem(
                422,
                "Invalid request",
                "multipart needs a 'scene' part (JSON)",
                [{"loc": ["scene"], "msg": "missing"}],
                slug="invalid-request",
            )
        text = (
            await scene_part.read() if isinstance(scene_part, UploadFile) else scene_part.encode()
        )
        glb = None
        if isinstance(mesh_part, UploadFile):
            glb = await mesh_of(form, mesh_part, settings)
        elif mesh_part is not None:
            raise Problem(
                422,
                "Invalid request",
                "the mesh part must be a file (model/gltf-binary)",
                [{"loc": ["mesh"], "msg": "expected a file part"}],
                slug="invalid-request",
            )
    finally:
        await form.close()
    try:
        # a scene part may hold tens of MB of JSON (a 28.8 MB one stalled the event loop for
        # 3.6 s): parse it in a thread
        data = await asyncio.to_thread(json.loads, text)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
        # the body is well-formed multipart: its scene field is what is invalid (422)
        raise SceneInvalid([{"loc": ["scene"], "msg": f"not valid JSON: {e}"}]) from None
    if not isinstance(data, dict):
        raise SceneInvalid([{"loc": ["scene"], "msg": "the scene must be a JSON object"}])
    if glb is not None:
        options = data.get("mesh", {})
        # the scene's mesh may still carry the loader's options for the uploaded model
        # (and an empty glb: the part's place, as an older answer's scene held it)
        if (
            isinstance(options, dict)
            and set(options) <= {"morph_weights", "scene", "glb"}
            and options.get("glb", "") == ""
        ):
            data = {**data, "mesh": {**options, "glb": ""}}  # the uploaded part replaces glb
            return data, glb
        if "mesh" in data:
            raise SceneInvalid(
                [
                    {
                        "loc": ["mesh"],
                        "msg": "the mesh is given twice: in the scene and as the mesh part",
                    }
                ]
            )
    return data, glb


async def parse_form(request: Request, body: bytes, settings: Settings) -> FormData:
    """A multipart body read whole (read_body), as its form; 400 when it is malformed."""

    async def stream() -> AsyncGenerator[bytes, None]:
        yield body

    parser = MultiPartParser(request.headers, stream(), max_part_size=settings.body_limit)
    try:
        return await parser.parse()
    except Exception as e:
        raise Problem(
            400,
            "Malformed multipart",
            f"the multipart body cannot be parsed ({e}): each part must open with '--' and "
            "the boundary that the Content-Type names, and the body end with that boundary "
            "and '--'",
            slug="malformed-multipart",
        ) from None


def check_limits(document: doc.Scene, settings: Settings) -> None:
    frames = document.frame_count()
    if frames > settings.max_frames:
        field = ["animation"] if document.animation is not None else ["views"]
        if document.turntable is not None and document.animation is None:
            field = ["turntable", "frames"]
        raise Problem(
            413,
            "Too many frames",
            f"the request makes {frames} frames (directions x animation times); this service "
            f"renders at most {settings.max_frames} a request (TOONLIT_MAX_FRAMES)",
            [{"loc": field, "msg": f"{frames} frames; the limit is {settings.max_frames}"}],
            slug="too-many-frames",
        )
    _check_pixels(document, settings)


def _check_pixels(document: doc.Scene, settings: Settings) -> None:
    # pixel art draws downscale x downscale pixels for each pixel of the answer
    k = document.downscale()
    pixels = document.image.width * document.image.height * k * k
    if pixels > settings.max_pixels:
        raise Problem(
            413,
            "Image too large",
            f"image is {document.image.width}x{document.image.height}"
            + (f" drawn {k}x larger (pixel_art.downscale)" if k > 1 else "")
            + f" = {pixels} pixels; the limit is {settings.max_pixels}",
            [{"loc": ["image"], "msg": f"more than {settings.max_pixels} pixels"}],
            slug="image-too-large",
        )


# what a dump's number takes while its answer is built: the arrays, their JSON (about 35 bytes)
# or zip member (45) text, and the answer beside them
DUMP_BYTES_A_VALUE = 65


def check_dump(scene: RenderScene, settings: Settings, frames: int = 1, spent: Any = None) -> None:
    """Refuse a dump too large to build within the service's memory (the per-vertex lists
    peaked at about 65 bytes a number: 3.8 GB for a 655k-vertex sphere's detail), before any
    work is done for it; one within the limit is charged to the request's budget `spent`
    (renderer.budget.Budget), beside every other request in flight."""
    if not scene.outputs.vertices:
        return
    detail = scene.outputs.vertex_detail
    values = dump_values(scene, detail=detail) * frames  # a dump a frame
    limit = settings.max_dump_values
    if values <= limit:
        if spent is not None:
            spent.charge(values * DUMP_BYTES_A_VALUE, ("outputs", "vertices"), "the dump")
        return
    n = scene.mesh.vertex_count
    plain = dump_values(scene, detail=False)
    field = "vertex_detail" if detail and plain <= limit else "vertices"
    hint = (
        f"set outputs.vertex_detail to false ({plain:,} numbers)"
        if field == "vertex_detail"
        else "set outputs.vertices to false, or ask for image/png, which carries no dump"
    )
    raise Problem(
        413,
        "Dump too large",
        f"the per-vertex dump would hold {values:,} numbers ({n:,} vertices x {values // n}); "
        f"this service's limit is {limit:,} (TOONLIT_MAX_DUMP_VALUES): {hint}",
        [
            {
                "loc": ["outputs", field],
                "msg": f"a dump of {values:,} numbers; the limit is {limit:,}",
            }
        ],
        slug="dump-too-large",
    )
