"""The render routes: POST /v1/render and POST /v1/shader. Validation and mesh decoding before
the draw and encoding after it run in the CPU pool; only the draw runs on the GL thread."""

from __future__ import annotations

import asyncio
import functools
import json
import time
from collections.abc import Callable
from concurrent.futures import Executor, Future
from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Request
from fastapi.responses import JSONResponse, Response
from starlette.background import BackgroundTask

from renderer import budget, shadergen
from renderer.gl.draw import Frame, finish_frames
from renderer.mesh import Mesh, MeshLimits
from renderer.scene import Scene as RenderScene
from schemas import scene as doc
from schemas.boundary import gltf_options, request_scenes
from schemas.parse import parse_scene
from service import memory
from service.http.answers import answer_bytes, choose_answer, frames_answer, server_timing, total
from service.http.cache import Cached, entity_tag, identity, none_match
from service.http.deps import cache_of, metrics_of, settings_dependency, settings_of, worker_of
from service.http.errors import Problem, model_not_stored
from service.http.limits import check_dump, check_limits, parse_request, read_request
from service.http.security import tenant_of
from service.models import ModelStore
from service.render import RenderResult, charge_frames, finish_render, image_answer
from service.settings import Settings, mesh_limits
from service.worker import Job, RenderWorker, WorkerStopped, cancels, fail, give, settle

router = APIRouter()


@dataclass(frozen=True)
class Drawing:
    """A render on its way: its first frame's scene, its GL job, and the future of its
    answer (the result and the answer's bytes)."""

    scene: RenderScene
    job: Job
    answer: Future[tuple[RenderResult, bytes]]


def identity_of(worker: RenderWorker, settings: Settings) -> str:
    """What besides the request decides an answer's bytes (service.http.cache)."""
    return identity(worker.gl_renderer, settings.png, settings.ubershader)


# every status a render or shader request can answer besides 200, each a problem document
PROBLEMS: dict[int | str, dict[str, Any]] = {
    code: {
        "description": why,
        "content": {
            "application/problem+json": {"schema": {"$ref": "#/components/schemas/Problem"}}
        },
    }
    for code, why in (
        (401, "An API key is needed (TOONLIT_API_KEYS)"),
        (403, "A cross-origin request from an origin not allowed"),
        (406, "Unsupported Accept"),
        (400, "Malformed body, or a Host this service does not answer to"),
        (408, "Headers or body too slow"),
        (412, "If-None-Match: * (it cannot hold for a render)"),
        (413, "Body, mesh, image, dump or the request's memory budget over a limit"),
        (415, "Wrong media type"),
        (422, "Invalid scene, naming the field"),
        (404, "mesh.model names a model not stored (POST /v1/models)"),
        (429, "Over the rate limit (TOONLIT_RATE_LIMIT), with Retry-After"),
        (503, "Busy or timed out, with Retry-After"),
        (507, "No room for the decoder's temporary files (TOONLIT_TMPDIR)"),
    )
}
# both bodies each route takes: the scene as JSON, or multipart with the scene part and a .glb
REQUEST_BODY: dict[str, Any] = {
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
                            "contentMediaType": "application/json",
                            "description": "the scene as JSON; its mesh may be omitted, or "
                            "hold only morph_weights",
                        },
                        "mesh": {
                            "type": "string",
                            "format": "binary",
                            "description": "a .glb (model/gltf-binary); a .gltf "
                            "(model/gltf+json) with each file it names as a further part whose "
                            "filename is that URI; or a zip (application/zip) of a .gltf or "
                            ".glb with its files",
                        },
                    },
                },
                "encoding": {
                    "scene": {"contentType": "application/json"},
                    "mesh": {"contentType": "model/gltf-binary, model/gltf+json, application/zip"},
                },
            },
        },
    }
}


def decode_scene(
    settings: Settings,
    document: doc.Scene,
    glb: bytes | None,
    deadline: float | None = None,
    store: ModelStore | None = None,
    spent: budget.Budget | None = None,
    tenant: str = "",
    answer: str = "application/json",
) -> list[RenderScene]:
    """The renderer's scenes, a frame each (schemas.boundary.request_scenes), with the
    uploaded .glb (a multipart part) as the mesh. Loading stops at `deadline` (perf_counter
    seconds), freeing its thread for other requests. Every charge goes to `spent`, the
    request's budget (which the caller closes once the answer is sent); without one, a budget
    of the settings' limit alone."""
    limits = mesh_limits(settings, deadline)
    if spent is None:
        spent = budget.Budget(settings.request_memory_bytes, deadline)
    # one memory budget and one deadline for every decoder this request reaches
    with budget.scope(spent):
        charge_frames(document, spent, answer)
        if document.mesh.model is None:
            return request_scenes(
                document, limits=limits, glb=glb, max_texture_size=settings.max_texture_size
            )
        glb, mesh = stored_model(document, limits, store, tenant)
        assert store is not None and document.mesh.model is not None
        # the model's images as the store keeps them decoded: a textured model's base colour
        # was decoded again by every request (20-45 ms of the textured Fox's)
        spent.seed_images(*store.images(tenant, document.mesh.model))
        scenes = request_scenes(
            document, limits=limits, glb=glb, mesh=mesh, max_texture_size=settings.max_texture_size
        )
        if mesh is not None:
            store.keep_images(tenant, document.mesh.model, mesh.images, spent.decoded_images())
        return scenes


def stored_model(
    document: doc.Scene, limits: MeshLimits, store: ModelStore | None, tenant: str = ""
) -> tuple[bytes, Mesh | None]:
    """The stored .glb that `mesh.model` names among the tenant's own, and for a single pose
    its decoded mesh (kept in the store after the first request). 404 naming the field when it
    is not stored: another tenant's model is not there, and answers so alike."""
    from renderer.gltf import from_glb

    ident = document.mesh.model
    assert ident is not None
    data = store.get(tenant, ident) if store is not None else None
    if store is None or data is None:
        raise model_not_stored(
            ident,
            ["mesh", "model"],
            "never uploaded, or let go to keep TOONLIT_MODEL_STORE_BYTES",
            "POST it to /v1/models again",
        )
    anim = document.animation
    if anim is not None and anim.sampling():
        return data, None  # several poses: decoded once for the request (gltf.poses)
    options = gltf_options(document)
    # None if the store let it go meanwhile: the request decodes its bytes itself
    mesh = store.mesh(
        tenant,
        ident,
        repr(options),
        lambda glb: from_glb(glb, limits=limits, source="mesh", options=options),
    )
    return data, mesh


def owner_of(request: Request) -> str:
    """Whose request, for the decoders' fair share: the API key's identity, else the client's
    address."""
    return tenant_of(request) or "addr:" + (request.client.host if request.client else "?")


def answer_key(tenant: str, tag: str) -> str:
    """Answers are kept per API key: a hit would tell one tenant what another rendered."""
    return f"{tenant}|{tag}"


Prepared = tuple[doc.Scene, str, str, "Cached | Drawing | None"]
# what the loop waits for: the document, its tag and identity, then not modified (None), a
# cached answer or the first frame's scene, and for a drawn scene its result and answer bytes
Outcome = tuple[
    doc.Scene, str, str, "Cached | RenderScene | None", "tuple[RenderResult, bytes] | None"
]


def one_wake(pool: Executor, prepare: Callable[[], Prepared]) -> tuple[Future[Outcome], list[Job]]:
    """`prepare` in `pool` and, when it sends scenes on to be drawn, the draw and the encode
    after it, as one future that settles once: the event loop wakes for the finished answer
    alone. (Woken between preparing and drawing, it took the GIL from the GL thread just as
    the draw began.) The list receives the draw's job, to be abandoned past the deadline."""
    out: Future[Outcome] = Future()
    jobs: list[Job] = []

    def run() -> None:
        try:
            document, tag, ident, got = prepare()
        except BaseException as e:
            fail(out, e)
            return
        if not isinstance(got, Drawing):
            give(out, (document, tag, ident, got, None))
            return
        jobs.append(got.job)
        scene, answer = got.scene, got.answer  # not the Drawing: it holds `answer` (a cycle)
        answer.add_done_callback(
            lambda a: settle(out, a, lambda drawn: (document, tag, ident, scene, drawn))
        )
        cancels(out, answer)  # a waiter that leaves takes the draw along

    try:
        pool.submit(run)
    except RuntimeError as e:  # the pool shut down with the service
        raise WorkerStopped(str(e)) from None
    return out, jobs


def draw_frames(scenes: list[RenderScene], deadline: float, renderer: Any) -> list[Frame]:
    """Every frame in one job on the one context (the same program, compiled once at most),
    stopping between frames once the request's deadline has passed: nobody waits for them."""
    frames = []
    # passes that draw in chunks (the screen outline's ink) stop at the deadline within a frame
    renderer.deadline = deadline
    try:
        # the frames' textures are uploaded (and mipmapped) once for all of them
        with renderer.textures_kept():
            for k, s in enumerate(scenes):
                if k and time.perf_counter() > deadline:
                    raise TimeoutError(
                        f"drawing frame {k} of {len(scenes)} passed the render timeout"
                    )
                # the finish (pixel art, the silhouette ring) runs in the CPU pool after the draw
                frames.append(renderer.render(s, finished=False))
    finally:
        renderer.deadline = None
    return frames


async def by_deadline(request: Request, deadline: float, awaitable: Any) -> Any:
    """`awaitable`'s result if it comes by `deadline` (perf_counter seconds), else the
    render timeout's error."""
    remaining = max(deadline - time.perf_counter(), 0.0)
    try:
        return await asyncio.wait_for(awaitable, remaining)
    except TimeoutError:
        timeout = settings_of(request).render_timeout
        raise TimeoutError(f"the render took longer than the {timeout:g} s timeout") from None


async def off_loop(request: Request, deadline: float, fn: Any, *args: Any) -> Any:
    """`fn(*args)` in the CPU pool by `deadline` (past it the thread finishes unseen)."""
    pool = request.app.state.cpu_pool
    return await by_deadline(
        request, deadline, asyncio.get_running_loop().run_in_executor(pool, fn, *args)
    )


@router.post(
    "/v1/render",
    summary="Render a scene",
    responses={
        200: {
            "description": "The final image (image/png; with views or a turntable the sprite "
            "sheet), the frames as an animated PNG (image/apng), everything as JSON, or a zip",
            "content": {
                "image/png": {"schema": {"type": "string", "format": "binary"}},
                "image/apng": {"schema": {"type": "string", "format": "binary"}},
                "application/json": {"schema": {"$ref": "#/components/schemas/RenderAnswer"}},
                "application/zip": {"schema": {"type": "string", "format": "binary"}},
            },
            "headers": {
                "Server-Timing": {
                    "description": "stages: decode, lighting, raster, readback, encode; "
                    "cache;desc=hit for an answer served from the answer cache",
                    "schema": {"type": "string"},
                },
                "ETag": {
                    "description": "strong entity tag: a hash of the resolved scene, the "
                    "uploaded mesh, the answer type and the renderer",
                    "schema": {"type": "string"},
                },
            },
        },
        304: {
            "description": "Not modified: If-None-Match named this request's entity tag",
            "headers": {"ETag": {"schema": {"type": "string"}}},
        },
        **PROBLEMS,
    },
    openapi_extra={
        **REQUEST_BODY,
        "parameters": [
            {
                "name": "If-None-Match",
                "in": "header",
                "required": False,
                "description": "entity tags of answers the client holds: 304 if one matches",
                "schema": {"type": "string"},
            }
        ],
    },
)
async def render(
    request: Request, settings: Annotated[Settings, Depends(settings_dependency)]
) -> Response:
    answer = choose_answer(request.headers.get("accept"))
    t0 = time.perf_counter()
    data, glb = await read_request(request, settings)
    worker = worker_of(request)

    def validate() -> tuple[doc.Scene, str, str]:
        """Validation and limits, and the answer's entity tag (a hash of the resolved scene,
        the uploaded mesh, the answer type and the renderer), in the CPU pool."""
        document = parse_scene(data)
        if answer in ("image/png", "image/apng"):
            # the answer holds the final image alone: neither the other images nor the
            # per-vertex dump are drawn, captured or encoded (the dump cost the opening
            # curl's knot about 5 of 20 ms)
            outputs = document.outputs.model_copy(
                update={"images": ["final"], "vertices": False, "vertex_detail": False}
            )
            document = document.model_copy(update={"outputs": outputs})
        check_limits(document, settings)
        ident = identity_of(worker, settings)
        return document, entity_tag(document, glb, answer, ident), ident

    def decode(document: doc.Scene) -> list[RenderScene]:
        """Mesh decoding: one renderer scene a frame."""
        scenes = decode_scene(settings, document, glb, deadline, store, spent, tenant, answer)
        check_dump(scenes[0], settings, frames=len(scenes), spent=spent)
        return scenes

    def finish(
        document: doc.Scene, scenes: list[RenderScene], decode_ms: float, frames: list[Frame]
    ) -> tuple[RenderResult, bytes]:
        """Encoding and the answer's bytes, in the CPU pool: a zip of a large dump deflates
        for a second, which neither the event loop nor the GL thread must wait out. The
        frames' finish first: pixel-art downscale, palette and the silhouette ring held the GL
        thread for up to 13 s."""
        frames = finish_frames(frames, scenes)
        many = document.several()
        if many and answer in ("image/png", "image/apng"):
            return image_answer(scenes, frames, decode_ms, animated=answer == "image/apng")
        results = [
            finish_render(s, f, decode_ms if k == 0 else 0.0)
            for k, (s, f) in enumerate(zip(scenes, frames, strict=True))
        ]
        if time.perf_counter() > deadline:
            # nobody waits past the deadline: skip packing the answer (a zip of a large dump
            # deflates for seconds) and free the thread
            raise TimeoutError("encoding the answer passed the render timeout")
        if many:
            return total(results), frames_answer(results, frames, document, answer)
        return results[0], answer_bytes(results[0], document, answer)

    cache = cache_of(request)
    store = request.app.state.model_store
    wanted = request.headers.get("if-none-match")
    tenant = tenant_of(request)

    pool = request.app.state.cpu_pool

    def prepare() -> Prepared:
        """Validation and the tag, then the answer's outcome: not modified (None), a cached
        answer, or the scenes decoded and sent on to be drawn and then encoded."""
        document, tag, ident = validate()
        if wanted is not None and wanted.strip() == "*":
            # RFC 9110 section 13.1.2: `*` is false for a resource that exists, and a POST
            # whose condition is false answers 412 (a 304 claimed the client held an answer)
            raise Problem(
                412,
                "Precondition failed",
                "If-None-Match: * cannot hold for a render; send the entity tags you hold",
                slug="precondition-failed",
            )
        if none_match(wanted, tag):
            return document, tag, ident, None
        hit = cache.get(answer_key(tenant, tag))
        if hit is not None:
            return document, tag, ident, hit
        scenes = decode(document)
        decode_ms = (time.perf_counter() - t0) * 1e3
        # every frame in one job on the one context: the same program, compiled once at most
        job, answered = worker.submit_then(
            functools.partial(draw_frames, scenes, deadline),
            functools.partial(finish, document, scenes, decode_ms),
            pool,
        )
        return document, tag, ident, Drawing(scenes[0], job, answered)

    # Only the draw runs on the GL thread: validation and mesh decoding before it and PNG
    # encoding after it run in the CPU pool, so they overlap other requests' draws. One
    # timeout covers all three.
    deadline = time.perf_counter() + settings.render_timeout  # from the body's arrival
    # the request's memory, granted by the process's account beside every other request in
    # flight, and given back once the answer is sent (or the request fails)
    spent = budget.Budget(
        settings.request_memory_bytes, deadline, request.app.state.memory, owner_of(request)
    )
    try:
        return await _answer(request, settings, answer, glb, spent, deadline, prepare, t0)
    except BaseException:
        spent.close()
        raise


async def _answer(
    request: Request,
    settings: Settings,
    answer: str,
    glb: bytes | None,
    spent: budget.Budget,
    deadline: float,
    prepare: Callable[[], Prepared],
    t0: float,
) -> Response:
    """The render's answer once `prepare` (in the CPU pool) and its draw are done; `spent` is
    closed after the answer is sent."""
    pool = request.app.state.cpu_pool
    worker = worker_of(request)
    cache = cache_of(request)
    tenant = tenant_of(request)
    outcome, jobs = one_wake(pool, prepare)
    try:
        document, tag, ident, got, drawn = await by_deadline(
            request, deadline, asyncio.wrap_future(outcome)
        )
    except TimeoutError:
        for job in jobs:
            job.abandoned = True  # not drawn if it has not started
        raise
    label = "not_modified" if got is None else "hit" if isinstance(got, Cached) else "miss"
    metrics_of(request).cache.labels(outcome=label).inc()
    if got is None:
        spent.close()
        return Response(status_code=304, headers={"ETag": tag})
    if isinstance(got, Cached):
        spent.close()
        return Response(
            got.content,
            media_type=got.media_type,
            headers={
                **got.headers,
                "ETag": tag,
                # the server's own time for the answer, from the body's arrival
                "Server-Timing": f"cache;desc=hit;dur={(time.perf_counter() - t0) * 1e3:.3f}",
            },
        )
    scene = got
    assert drawn is not None
    result, content = drawn
    for stage, ms in result.timings_ms.items():
        metrics_of(request).stage_seconds.labels(stage=stage).observe(ms / 1e3)
    headers = {
        "Server-Timing": server_timing(result.timings_ms),
        # what was ignored or decided: listed in JSON and zip answers, counted here
        "Toonlit-Warnings": str(len(scene.warnings)),
    }
    if answer == "application/zip":
        headers["Content-Disposition"] = 'attachment; filename="render.zip"'
    if identity_of(worker, settings) != ident:
        # the process's first render made the context that the tag names: tag it again
        tag = await off_loop(
            request, deadline, entity_tag, document, glb, answer, identity_of(worker, settings)
        )
    cache.put(answer_key(tenant, tag), Cached(content, answer, dict(headers)))
    headers["ETag"] = tag
    # after a large render, once the answer is sent, its freed heap goes back to the system
    # the whole answer's frames, not the first one's: every frame's images were held
    frames = document.frame_count()
    pixels = scene.image.width * scene.image.height * frames
    # decoded textures count too: a texture-heavy render leaves its images' heap behind
    textures = {id(t): t.texels.nbytes for t in scene.textures}
    textures |= {id(t): t.texels.nbytes for b in scene.batches for t in b.textures}
    held = len(content) + sum(textures.values())
    trim = memory.is_large(pixels, scene.mesh.vertex_count * frames, held)

    def after_sending() -> None:
        spent.close()
        if trim:
            memory.release_free_memory()

    return Response(
        content, media_type=answer, headers=headers, background=BackgroundTask(after_sending)
    )


@router.post(
    "/v1/shader",
    summary="The scene's shader key and generated GLSL; nothing is rendered",
    responses={
        200: {
            "content": {
                "application/json": {"schema": {"$ref": "#/components/schemas/ShaderAnswer"}}
            },
            "description": "key and GLSL",
        },
        **PROBLEMS,
    },
    openapi_extra=REQUEST_BODY,
)
async def shader(
    request: Request, settings: Annotated[Settings, Depends(settings_dependency)]
) -> JSONResponse:
    document, glb = await parse_request(request, settings)

    store = request.app.state.model_store
    tenant = tenant_of(request)

    def job() -> dict[str, Any]:  # generation touches no GL: the GL thread is not needed
        # the scene is decoded (and charged) to be keyed, though nothing is drawn
        with budget.Budget(settings.request_memory_bytes, deadline, memory, owner) as spent:
            scene = decode_scene(settings, document, glb, deadline, store, spent, tenant)[0]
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
    memory = request.app.state.memory
    owner = owner_of(request)
    return JSONResponse(await off_loop(request, deadline, job))
