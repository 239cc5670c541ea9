"""The HTTP service: app factory, lifespan-owned render worker, routes."""

from __future__ import annotations

import asyncio
import base64
import io
import json
import logging
import os
import time
import zipfile
from collections.abc import AsyncGenerator, AsyncIterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import numpy as np
from fastapi import FastAPI, Request
from fastapi.openapi.utils import get_openapi
from fastapi.responses import FileResponse, JSONResponse, PlainTextResponse, Response
from starlette.background import BackgroundTask
from starlette.datastructures import UploadFile
from starlette.formparsers import MultiPartParser
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from renderer import shadergen
from renderer.gl.context import jit_mode
from renderer.gl.draw import Frame
from renderer.gltf import from_glb
from renderer.gx.evaluate import dump_values
from renderer.images import decode_image, encode_png
from renderer.mesh import MeshLimits
from renderer.scene import Scene as RenderScene
from schemas import scene as doc
from schemas.boundary import gltf_options, to_render_scene
from schemas.parse import SceneInvalid, parse_scene
from service import errors, memory
from service.errors import Problem
from service.metrics import Metrics
from service.render import STAGES, RenderResult, finish_render, json_bytes
from service.settings import Settings, get_settings, unknown_names
from service.worker import RenderWorker

STATIC = Path(__file__).parent / "static"
log = logging.getLogger("toonlit.app")
DEMO_SCENE = Path(__file__).parent / "demo" / "demo_scene.json"
ANSWERS = ("image/png", "application/json", "application/zip")
ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # fixed member dates: same scene, same bytes


# --------------------------------------------------------------------------------- helpers


def choose_answer(accept: str | None) -> str:
    """The answer's media type from the Accept header; 406 when none is offered."""
    if not accept or not accept.strip():
        return "image/png"
    offers: list[tuple[float, int, str]] = []
    for order, part in enumerate(accept.split(",")):
        fields = [f.strip() for f in part.split(";")]
        media = fields[0].lower()
        q = 1.0
        for f in fields[1:]:
            if f.startswith("q="):
                try:
                    q = float(f[2:])
                except ValueError:
                    q = 0.0
        if q <= 0:
            continue
        if media in ("*/*", "image/*"):
            media = "image/png"
        elif media == "application/*":
            media = "application/json"
        if media in ANSWERS:
            offers.append((-q, order, media))
    if not offers:
        raise Problem(
            406,
            "Not acceptable",
            f"Accept {accept!r} offers none of {', '.join(ANSWERS)}",
            slug="not-acceptable",
        )
    return sorted(offers)[0][2]


async def read_body(request: Request, limit: int) -> bytes:
    """The body, refused with 413 as soon as it passes the limit (never read whole first)."""
    length = request.headers.get("content-length")
    if length is not None and length.isdigit() and int(length) > limit:
        raise Problem(
            413,
            "Body too large",
            f"the body has {length} bytes; the limit is {limit}",
            slug="body-too-large",
        )
    chunks: list[bytes] = []
    size = 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise Problem(
                413,
                "Body too large",
                f"the body passed the limit of {limit} bytes",
                slug="body-too-large",
            )
        chunks.append(chunk)
    return b"".join(chunks)


async def parse_request(request: Request, settings: Settings) -> tuple[doc.Scene, bytes | None]:
    """The scene document and, for multipart requests, the uploaded .glb bytes."""
    data, glb = await read_request(request, settings)
    # validation of a large document takes a while: keep it off the event loop (it touches
    # no GL, so any thread will do)
    return await asyncio.to_thread(parse_scene, data), glb


async def read_request(
    request: Request, settings: Settings
) -> tuple[bytes | dict[str, Any], bytes | None]:
    """The scene as sent (JSON bytes, or the multipart scene part's object) and, for multipart
    requests, the uploaded .glb bytes; validation is the caller's (parse_scene)."""
    ctype = request.headers.get("content-type", "")
    media = ctype.split(";")[0].strip().lower()
    if media not in ("application/json", "multipart/form-data"):
        raise Problem(
            415,
            "Unsupported media type",
            f"Content-Type {ctype or '(none)'!r}: send application/json or multipart/form-data",
            slug="unsupported-media-type",
        )
    body = await read_body(request, settings.body_limit)
    if media == "application/json":
        return body, None

    async def stream() -> AsyncGenerator[bytes, None]:
        yield body

    parser = MultiPartParser(request.headers, stream(), max_part_size=settings.body_limit)
    try:
        form = await parser.parse()
    except Exception as e:
        raise Problem(
            400,
            "Malformed multipart",
            f"the multipart body cannot be parsed ({e}): each part must open with '--' and "
            "the boundary that the Content-Type names, and the body end with that boundary "
            "and '--'",
            slug="malformed-multipart",
        ) from None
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
            mtype = (mesh_part.content_type or "").lower()
            if mtype not in ("model/gltf-binary", "application/octet-stream"):
                raise Problem(
                    415,
                    "Unsupported media type",
                    f"the mesh part is {mtype or '(untyped)'}; send model/gltf-binary",
                    [{"loc": ["mesh"], "msg": "expected model/gltf-binary"}],
                    slug="unsupported-media-type",
                )
            glb = await mesh_part.read()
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
        data = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
        raise SceneInvalid(
            [{"loc": ["scene"], "msg": f"not valid JSON: {e}"}], malformed=True
        ) from None
    if not isinstance(data, dict):
        raise SceneInvalid([{"loc": ["scene"], "msg": "the scene must be a JSON object"}])
    if glb is not None:
        options = data.get("mesh", {})
        # the scene's mesh may still carry the loader's options for the uploaded model
        if isinstance(options, dict) and set(options) <= {"morph_weights"}:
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


def check_limits(document: doc.Scene, settings: Settings) -> None:
    pixels = document.image.width * document.image.height
    if pixels > settings.max_pixels:
        raise Problem(
            413,
            "Image too large",
            f"image is {document.image.width}x{document.image.height} = {pixels} pixels; the limit is {settings.max_pixels}",
            [{"loc": ["image"], "msg": f"more than {settings.max_pixels} pixels"}],
            slug="image-too-large",
        )


def check_dump(scene: RenderScene, settings: Settings) -> None:
    """Refuse a dump too large to build within the service's memory (the per-vertex lists
    peaked at about 65 bytes a number: 3.8 GB for a 655k-vertex sphere's detail), before any
    work is done for it."""
    if not scene.outputs.vertices:
        return
    detail = scene.outputs.vertex_detail
    values = dump_values(scene, detail=detail)
    limit = settings.max_dump_values
    if values <= limit:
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


def server_timing(timings: dict[str, float]) -> str:
    return ", ".join(f"{k};dur={timings.get(k, 0.0):.3f}" for k in STAGES)


def _npz(vertices: dict[str, Any]) -> bytes:
    """The dump's arrays in numpy's .npz format, written with fixed dates (deterministic)."""
    arrays: dict[str, np.ndarray] = {}
    for key in ("position_eye", "normal_eye", "color0", "alpha0", "color1", "alpha1"):
        arrays[key] = np.asarray(vertices[key])
    for k, st in enumerate(vertices["texcoords"]):
        arrays[f"texcoords_{k}"] = np.asarray(st, dtype=np.float64).reshape(-1, 2)
    for k, tx in zip(vertices["texel_texgens"], vertices["texels"], strict=True):
        arrays[f"texels_{k}"] = np.asarray(tx, dtype=np.int64).reshape(-1, 2)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, arr in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, arr, allow_pickle=False)
            z.writestr(zipfile.ZipInfo(f"{name}.npy", ZIP_DATE), member.getvalue())
    return buf.getvalue()


def zip_answer(result: RenderResult, document: doc.Scene) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, png in result.images.items():
            z.writestr(zipfile.ZipInfo(f"{name}.png", ZIP_DATE), png)
        if result.vertices is not None:
            z.writestr(
                zipfile.ZipInfo("vertices.json", ZIP_DATE),
                json_bytes(result.vertices),
            )
            z.writestr(zipfile.ZipInfo("vertices.npz", ZIP_DATE), _npz(result.vertices))
        filled = document.model_dump(mode="json", exclude_none=True)
        z.writestr(zipfile.ZipInfo("scene.json", ZIP_DATE), json.dumps(filled, indent=1))
        if result.scene.warnings:
            z.writestr(
                zipfile.ZipInfo("warnings.json", ZIP_DATE),
                json.dumps(list(result.scene.warnings), indent=1),
            )
    return buf.getvalue()


def answer_bytes(result: RenderResult, document: doc.Scene, answer: str) -> bytes:
    """The body of a render's answer in the media type the client accepted."""
    if answer == "image/png":
        return result.images["final"]
    if answer == "application/zip":
        return zip_answer(result, document)
    body = {
        "images": {k: base64.b64encode(v).decode() for k, v in result.images.items()},
        "vertices": result.vertices,
        "shader_key": result.shader_key,
        "timings_ms": result.timings_ms,
        "warnings": list(result.scene.warnings),
    }
    return json_bytes(body)


# ------------------------------------------------------------------------------ middleware


class MetricsMiddleware:
    """Counts requests by route and status and times them (pure ASGI: bodies still stream)."""

    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        status = {"code": 500}
        t0 = time.perf_counter()

        async def capture(message: Message) -> None:
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, capture)
        finally:
            route = scope.get("route")
            path = getattr(route, "path", None) or "unmatched"
            self.metrics.inc(
                "toonlit_requests_total",
                "HTTP requests by route and status",
                route=path,
                status=str(status["code"]),
            )
            self.metrics.observe(
                "toonlit_request_seconds",
                "HTTP request latency by route",
                time.perf_counter() - t0,
                route=path,
            )


# ------------------------------------------------------------------------------------ app


def warm_codecs() -> None:
    decode_image(encode_png(np.zeros((1, 1, 4), np.uint8)), ("warm-up",))


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()
    # python-multipart logs a warning for every malformed body before raising; the client gets
    # that message in its 400 problem, and a stream of bad bodies should not flood the log
    logging.getLogger("python_multipart").setLevel(logging.ERROR)
    for name in unknown_names():
        log.warning("ignoring %s: no setting has that name (see README, Settings)", name)
    metrics = Metrics()
    limits = MeshLimits(settings.max_vertices, settings.max_triangles)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        worker = RenderWorker(settings.queue_size, ubershader=settings.ubershader)
        app.state.worker = worker
        # Decoding and encoding beside the GL thread: one thread a core is enough to overlap
        # the draws, and fewer threads keep fewer malloc arenas resident.
        app.state.cpu_pool = ThreadPoolExecutor(
            max_workers=max(2, os.cpu_count() or 2), thread_name_prefix="toonlit-cpu"
        )
        worker.start()
        loop = asyncio.get_running_loop()
        # OpenImageIO loads its PNG plugin on first use (about 30 ms): pay it at start-up,
        # beside the GL context's creation, rather than in the first request
        await loop.run_in_executor(app.state.cpu_pool, warm_codecs)
        await loop.run_in_executor(None, worker.ready.wait, 30.0)
        try:
            yield
        finally:
            await loop.run_in_executor(None, worker.stop)
            app.state.cpu_pool.shutdown(wait=False, cancel_futures=True)

    app = FastAPI(
        title="toonlit",
        version="0.1.0",
        description="Toon-lit rendering of glTF scenes: GX achromatic lighting into ramp textures.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.metrics = metrics
    errors.install(app)
    app.add_middleware(MetricsMiddleware, metrics=metrics)

    def worker_of(request: Request) -> RenderWorker:
        w: RenderWorker = request.app.state.worker
        return w

    def cache_stat(name: str) -> float:
        w: RenderWorker | None = getattr(app.state, "worker", None)
        r = w.renderer if w is not None else None
        return float(getattr(r.cache.stats, name)) if r is not None else 0.0

    metrics.gauge(
        "toonlit_program_cache_hits",
        "program cache hits of the live GL context",
        lambda: cache_stat("hits"),
    )
    metrics.gauge(
        "toonlit_program_cache_misses",
        "program cache misses of the live GL context",
        lambda: cache_stat("misses"),
    )
    metrics.gauge(
        "toonlit_queue_depth",
        "renders waiting for the GL worker",
        lambda: float(app.state.worker.depth) if hasattr(app.state, "worker") else 0.0,
    )
    metrics.gauge(
        "toonlit_contexts_created",
        "GL contexts the worker has created",
        lambda: float(app.state.worker.contexts_created) if hasattr(app.state, "worker") else 0.0,
    )

    def decode_scene(document: doc.Scene, glb: bytes | None) -> RenderScene:
        """The renderer's scene, with the uploaded .glb (a multipart part) as its mesh."""
        mesh = (
            from_glb(glb, limits=limits, source="mesh", options=gltf_options(document))
            if glb is not None
            else None
        )
        return to_render_scene(
            document, limits=limits, mesh=mesh, max_texture_size=settings.max_texture_size
        )

    async def by_deadline(deadline: float, awaitable: Any) -> Any:
        """`awaitable`'s result if it comes by `deadline` (perf_counter seconds), else the
        render timeout's error."""
        remaining = max(deadline - time.perf_counter(), 0.0)
        try:
            return await asyncio.wait_for(awaitable, remaining)
        except TimeoutError:
            raise TimeoutError(
                f"the render took longer than the {settings.render_timeout:g} s timeout"
            ) from None

    async def run_job(request: Request, fn: Any, deadline: float) -> Any:
        """`fn(renderer)` on the GL thread by `deadline`. Past it the job is abandoned if it
        has not started, and finishes unseen if it has."""
        job = worker_of(request).submit(fn)
        try:
            return await by_deadline(deadline, asyncio.wrap_future(job.future))
        except TimeoutError:
            job.abandoned = True
            raise

    async def off_loop(request: Request, deadline: float, fn: Any, *args: Any) -> Any:
        """`fn(*args)` in the CPU pool by `deadline` (past it the thread finishes unseen)."""
        pool = request.app.state.cpu_pool
        return await by_deadline(
            deadline, asyncio.get_running_loop().run_in_executor(pool, fn, *args)
        )

    @app.post(
        "/v1/render",
        summary="Render a scene",
        responses={
            200: {
                "description": "The final image (image/png), everything as JSON, or a zip",
                "content": {
                    "image/png": {"schema": {"type": "string", "format": "binary"}},
                    "application/json": {"schema": {"$ref": "#/components/schemas/RenderAnswer"}},
                    "application/zip": {"schema": {"type": "string", "format": "binary"}},
                },
                "headers": {
                    "Server-Timing": {
                        "description": "stages: decode, lighting, raster, readback, encode",
                        "schema": {"type": "string"},
                    }
                },
            },
            **{
                code: {
                    "description": why,
                    "content": {
                        "application/problem+json": {
                            "schema": {"$ref": "#/components/schemas/Problem"}
                        }
                    },
                }
                for code, why in (
                    (400, "Malformed body"),
                    (406, "Unsupported Accept"),
                    (413, "Too large"),
                    (415, "Wrong media type"),
                    (422, "Invalid scene"),
                    (503, "Busy or timed out"),
                )
            },
        },
        openapi_extra={
            "requestBody": {
                "required": True,
                "content": {
                    "application/json": {"schema": {"$ref": "#/components/schemas/Scene"}},
                    "multipart/form-data": {
                        "schema": {
                            "type": "object",
                            "required": ["scene"],
                            "properties": {
                                "scene": {
                                    "type": "string",
                                    "description": "the scene as JSON; its mesh may be omitted",
                                },
                                "mesh": {
                                    "type": "string",
                                    "format": "binary",
                                    "description": "a .glb (model/gltf-binary)",
                                },
                            },
                        }
                    },
                },
            }
        },
    )
    async def render(request: Request) -> Response:
        answer = choose_answer(request.headers.get("accept"))
        t0 = time.perf_counter()
        data, glb = await read_request(request, settings)

        def decode() -> tuple[doc.Scene, RenderScene]:
            """Validation, limits and mesh decoding, in one trip to the CPU pool."""
            document = parse_scene(data)
            if answer == "image/png":
                # the answer holds the final image alone: neither the other images nor the
                # per-vertex dump are drawn, captured or encoded (the dump cost the README's
                # knot about 5 of 20 ms)
                outputs = document.outputs.model_copy(
                    update={"images": ["final"], "vertices": False, "vertex_detail": False}
                )
                document = document.model_copy(update={"outputs": outputs})
            check_limits(document, settings)
            scene = decode_scene(document, glb)
            check_dump(scene, settings)
            return document, scene

        # Only the draw runs on the GL thread: validation and mesh decoding before it and PNG
        # encoding after it run in the CPU pool, so they overlap other requests' draws. One
        # timeout covers all three.
        deadline = time.perf_counter() + settings.render_timeout  # from the body's arrival
        document, scene = await off_loop(request, deadline, decode)
        decode_ms = (time.perf_counter() - t0) * 1e3
        frame: Frame = await run_job(request, lambda renderer: renderer.render(scene), deadline)

        def finish() -> tuple[RenderResult, bytes]:
            """Encoding and the answer's bytes, in one trip to the CPU pool: a zip of a large
            dump deflates for a second, which the event loop must not wait out."""
            result = finish_render(scene, frame, decode_ms)
            return result, answer_bytes(result, document, answer)

        result, content = await off_loop(request, deadline, finish)
        for stage, ms in result.timings_ms.items():
            metrics.observe(
                "toonlit_stage_seconds", "render latency by stage", ms / 1e3, stage=stage
            )
        headers = {
            "Server-Timing": server_timing(result.timings_ms),
            # what was ignored or decided: listed in JSON and zip answers, counted here
            "Toonlit-Warnings": str(len(scene.warnings)),
        }
        if answer == "application/zip":
            headers["Content-Disposition"] = 'attachment; filename="render.zip"'
        # after a large render, once the answer is sent, its freed heap goes back to the system
        pixels = scene.image.width * scene.image.height
        trim = memory.is_large(pixels, scene.mesh.vertex_count, len(content))
        return Response(
            content,
            media_type=answer,
            headers=headers,
            background=BackgroundTask(memory.release_free_memory) if trim else None,
        )

    @app.post(
        "/v1/shader",
        summary="The scene's shader key and generated GLSL; nothing is rendered",
        responses={
            200: {
                "content": {
                    "application/json": {"schema": {"$ref": "#/components/schemas/ShaderAnswer"}}
                },
                "description": "key and GLSL",
            }
        },
        openapi_extra={
            "requestBody": {
                "required": True,
                "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Scene"}}},
            }
        },
    )
    async def shader(request: Request) -> JSONResponse:
        document, glb = await parse_request(request, settings)

        def job() -> dict[str, Any]:  # generation touches no GL: the GL thread is not needed
            scene = decode_scene(document, glb)
            key = shadergen.make_key(scene, uber=settings.ubershader)
            src = shadergen.generate(key)
            capture = shadergen.generate(
                shadergen.make_key(scene, uber=settings.ubershader, capture=True)
            )
            return {
                "shader_key": key.canonical(),
                "digest": key.digest(),
                "key": json.loads(key.canonical()),
                "vertex": src.vertex,
                "fragment": src.fragment,
                "capture_vertex": capture.vertex,
                "varyings": list(capture.varyings),
            }

        deadline = time.perf_counter() + settings.render_timeout
        return JSONResponse(await off_loop(request, deadline, job))

    @app.get("/healthz", summary="The process is alive (touches no GL)")
    async def healthz() -> dict[str, str]:
        return {"status": "ok"}

    @app.get(
        "/readyz",
        summary="A GL context exists and has drawn a test frame",
        responses={503: {"description": "not ready"}},
    )
    async def readyz(request: Request) -> JSONResponse:
        w = worker_of(request)
        if w.ready.is_set() and w.renderer is not None:
            return JSONResponse(
                {
                    "status": "ready",
                    "gl_renderer": w.renderer.renderer,
                    "jit": jit_mode(w.renderer.renderer),
                }
            )
        raise Problem(
            503,
            "Not ready",
            w.error or "the GL context is not ready yet",
            headers={"Retry-After": "1"},
            slug="not-ready",
        )

    @app.get("/metrics", summary="Prometheus metrics", response_class=PlainTextResponse)
    async def metrics_route() -> PlainTextResponse:
        return PlainTextResponse(metrics.render(), media_type="text/plain; version=0.0.4")

    @app.get("/v1/demo-scene", summary="The demo scene the preview page starts from")
    async def demo_scene() -> JSONResponse:
        return JSONResponse(json.loads(DEMO_SCENE.read_text()))

    @app.get(
        "/v1/stage-presets",
        summary="Each stage preset's colour and alpha op (a, b, c, d, bias, scale)",
    )
    async def stage_presets() -> dict[str, dict[str, dict[str, Any]]]:
        ops = {n: doc.stage_ops(doc.Stage.model_validate({"preset": n})) for n in doc.PRESET_OPS}
        return {name: {"color": c, "alpha": a} for name, (c, a) in ops.items()}

    @app.get("/", include_in_schema=False)
    async def index() -> FileResponse:
        return FileResponse(STATIC / "index.html", media_type="text/html")

    @app.get("/static/{name}", include_in_schema=False)
    async def static(name: str) -> FileResponse:
        path = (STATIC / name).resolve()
        if path.parent != STATIC.resolve() or not path.is_file():
            raise Problem(404, "Not found", f"no static file {name!r}")
        return FileResponse(path)

    def openapi() -> dict[str, Any]:
        if app.openapi_schema:
            return app.openapi_schema
        schema = get_openapi(
            title=app.title, version=app.version, description=app.description, routes=app.routes
        )
        components = schema.setdefault("components", {}).setdefault("schemas", {})
        scene_schema = doc.Scene.model_json_schema(
            ref_template="#/components/schemas/{model}", mode="validation"
        )
        components.update(scene_schema.pop("$defs", {}))
        components["Scene"] = scene_schema
        components["Problem"] = PROBLEM_SCHEMA
        components["RenderAnswer"] = RENDER_ANSWER_SCHEMA
        components["ShaderAnswer"] = SHADER_ANSWER_SCHEMA
        app.openapi_schema = schema
        return schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app


PROBLEM_SCHEMA: dict[str, Any] = {
    "type": "object",
    "description": "RFC 9457 problem details",
    "required": ["type", "title", "status", "detail"],
    "properties": {
        "type": {"type": "string"},
        "title": {"type": "string"},
        "status": {"type": "integer"},
        "detail": {"type": "string"},
        "errors": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "loc": {
                        "type": "array",
                        "items": {"anyOf": [{"type": "string"}, {"type": "integer"}]},
                    },
                    "msg": {"type": "string"},
                },
            },
        },
    },
}
RENDER_ANSWER_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "images": {
            "type": "object",
            "additionalProperties": {
                "type": "string",
                "contentEncoding": "base64",
                "contentMediaType": "image/png",
            },
        },
        "vertices": {
            "type": ["object", "null"],
            "description": "the per-vertex dump of spec/api.md",
        },
        "shader_key": {"type": "string"},
        "timings_ms": {"type": "object", "additionalProperties": {"type": "number"}},
    },
}
SHADER_ANSWER_SCHEMA: dict[str, Any] = {
    "type": "object",
    "properties": {
        "shader_key": {"type": "string"},
        "digest": {"type": "string"},
        "key": {"type": "object"},
        "vertex": {"type": "string"},
        "fragment": {"type": ["string", "null"]},
        "capture_vertex": {"type": "string"},
        "varyings": {"type": "array", "items": {"type": "string"}},
    },
}
