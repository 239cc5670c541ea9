"""What a route reads from the app, as FastAPI dependencies: the settings, the metrics
registry, the render worker (all owned by the app and its lifespan)."""

from __future__ import annotations

from fastapi import Request

from service.http.cache import AnswerCache
from service.http.metrics import Metrics
from service.settings import Settings
from service.worker import RenderWorker


def settings_of(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


async def settings_dependency(request: Request) -> Settings:
    """settings_of as a FastAPI dependency: a coroutine, which FastAPI runs on the loop (a
    plain function it sends to its threadpool, a thread hop every request)."""
    return settings_of(request)


def metrics_of(request: Request) -> Metrics:
    metrics: Metrics = request.app.state.metrics
    return metrics


def worker_of(request: Request) -> RenderWorker:
    worker: RenderWorker = request.app.state.worker
    return worker


def cache_of(request: Request) -> AnswerCache:
    cache: AnswerCache = request.app.state.answer_cache
    return cache
