"""The HTTP service's app factory: settings, the lifespan that owns the render worker and the
CPU pool, error handlers, middleware, the routers and the published OpenAPI document."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager

import numpy as np
from fastapi import FastAPI
from starlette.middleware.cors import CORSMiddleware

from renderer import budget, sandbox
from renderer.cpus import usable_cpus
from renderer.images import decode_image, encode_png, set_png_mode, set_temp_root, sweep_folders
from service.http import errors, export, ops, routes, store
from service.http.cache import AnswerCache
from service.http.metrics import Metrics, MetricsMiddleware
from service.http.openapi import install_openapi
from service.http.security import SecurityMiddleware
from service.models import ModelStore
from service.settings import Settings, comma_list, get_settings, unknown_names
from service.worker import RenderWorker

log = logging.getLogger("toonlit.app")


def warm_codecs() -> None:
    decode_image(encode_png(np.zeros((1, 1, 4), np.uint8)), ("warm-up",))


def tenant_share(settings: Settings) -> int:
    """One tenant's share of the model store (TOONLIT_MODEL_STORE_TENANT_BYTES; by default a
    quarter of the store once API keys make several tenants)."""
    if settings.model_store_tenant_bytes:
        return settings.model_store_tenant_bytes
    keyed = bool(settings.api_keys or settings.api_key_file)
    return settings.model_store_bytes // 4 if keyed else settings.model_store_bytes


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()
    set_png_mode(settings.png)
    set_temp_root(settings.tmpdir)
    # python-multipart logs a warning for every malformed body before raising; the client gets
    # that message in its 400 problem, and a stream of bad bodies should not flood the log
    logging.getLogger("python_multipart").setLevel(logging.ERROR)
    for name in unknown_names():
        log.warning("ignoring %s: no setting has that name (see docs/service.md, Settings)", name)
    metrics = Metrics()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        worker = RenderWorker(
            settings.queue_size,
            ubershader=settings.ubershader,
            workers=settings.gl_workers,
            frame_budget=settings.frame_cache_bytes,
        )
        app.state.worker = worker
        # Decoding and encoding beside the GL thread: one thread a core overlaps the draws,
        # and fewer threads keep fewer malloc arenas resident; but at least four, so that two
        # slow uploads (a model within the limits may take seconds to place) leave threads
        # for the small renders behind them
        app.state.cpu_pool = ThreadPoolExecutor(
            max_workers=max(4, usable_cpus()), thread_name_prefix="toonlit-cpu"
        )
        worker.start()
        loop = asyncio.get_running_loop()
        # the decoders' folders an earlier process left (killed before it could remove them)
        swept = await loop.run_in_executor(None, sweep_folders)
        if swept:
            log.info("removed %d temporary folders that stopped processes left", swept)
        # the decoders that cannot be interrupted run in processes of their own
        # (renderer.sandbox); started beside the GL context, their forkserver imports them once
        app.state.sandbox = await loop.run_in_executor(
            None, sandbox.start, settings.decode_workers, settings.decode_timeout
        )
        # OpenImageIO loads its PNG plugin on first use (about 30 ms): pay it at start-up,
        # beside the GL context's creation, rather than in the first request
        await loop.run_in_executor(app.state.cpu_pool, warm_codecs)
        await loop.run_in_executor(None, worker.ready.wait, 30.0)
        try:
            yield
        finally:
            # running decodes are stopped, not waited for: their requests end with the server
            await loop.run_in_executor(None, sandbox.stop)
            await loop.run_in_executor(None, worker.stop)
            app.state.cpu_pool.shutdown(wait=False, cancel_futures=True)

    app = FastAPI(
        title="toonlit",
        version="0.1.0",
        description="Toon-lit rendering of glTF scenes: GX achromatic lighting into ramp textures.",
        lifespan=lifespan,
        # Swagger UI loads its scripts from a CDN: off unless asked for (openapi.json stays)
        docs_url="/docs" if settings.docs else None,
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.metrics = metrics
    app.state.answer_cache = answer_cache = AnswerCache(settings.answer_cache_bytes)
    # one account of memory for the process: requests in flight and the model store
    app.state.memory = memory = budget.Process(settings.memory_bytes)
    app.state.model_store = ModelStore(
        settings.model_store_bytes, memory, tenant_bytes=tenant_share(settings)
    )
    errors.install(app)
    # outermost last: metrics see every answer, CORS answers allowed origins' preflights,
    # then keys, rate and origin checks, then the routes
    app.add_middleware(SecurityMiddleware, settings=settings)
    origins = comma_list(settings.cors_origins)
    if origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=origins,
            allow_methods=["GET", "POST", "DELETE"],
            allow_headers=["Authorization", "Content-Type", "Accept", "If-None-Match"],
            expose_headers=["Server-Timing", "Toonlit-Warnings", "Retry-After", "ETag"],
        )
    app.add_middleware(MetricsMiddleware, metrics=metrics)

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
        "toonlit_answer_cache_bytes",
        "bytes of the render answers kept in memory",
        lambda: float(answer_cache.bytes),
    )
    metrics.gauge(
        "toonlit_memory_granted_bytes",
        "bytes of the process's memory budget (TOONLIT_MEMORY_BYTES) held by work in flight "
        "and the model store",
        lambda: float(memory.used),
    )
    metrics.gauge(
        "toonlit_memory_refusals",
        "charges refused because the process's memory budget was held by other work (503s)",
        lambda: float(memory.refused),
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
    app.include_router(routes.router)
    app.include_router(export.router)
    app.include_router(store.router)
    app.include_router(ops.router)
    install_openapi(app)
    return app
