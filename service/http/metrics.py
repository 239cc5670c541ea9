"""Metrics through prometheus-client (the names the hand-written registry had), and the
middleware that counts and times every request."""

from __future__ import annotations

import json
import logging
import re
import time
import uuid
from collections.abc import Callable
from datetime import UTC, datetime

import prometheus_client
from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from starlette.types import ASGIApp, Message, Receive, Scope, Send

BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0)
# the *_created series would double the output for a timestamp nobody scrapes for
prometheus_client.disable_created_metrics()  # type: ignore[no-untyped-call]


class Metrics:
    """The service's metrics (prometheus-client), in a registry of the app's own."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        self.requests = Counter(
            "toonlit_requests",
            "HTTP requests by route and status",
            ["route", "status"],
            registry=self.registry,
        )
        self.request_seconds = Histogram(
            "toonlit_request_seconds",
            "HTTP request latency by route",
            ["route"],
            buckets=BUCKETS,
            registry=self.registry,
        )
        self.stage_seconds = Histogram(
            "toonlit_stage_seconds",
            "render latency by stage",
            ["stage"],
            buckets=BUCKETS,
            registry=self.registry,
        )

        self.cache = Counter(
            "toonlit_answer_cache",
            "render answers by cache outcome: hit (served from memory), miss (rendered), "
            "not_modified (304 to If-None-Match)",
            ["outcome"],
            registry=self.registry,
        )

    def gauge(self, name: str, help: str, fn: Callable[[], float]) -> None:
        Gauge(name, help, registry=self.registry).set_function(fn)

    def render(self) -> bytes:
        return generate_latest(self.registry)


_REQUEST_ID = re.compile(r"[A-Za-z0-9._:-]{1,128}")
access_log = logging.getLogger("toonlit.access")


class MetricsMiddleware:
    """Counts requests by route and status and times them, gives each request an id (the
    client's X-Request-ID when it is a plain token, else a new one; echoed on the answer) and
    writes one JSON access-log line a request (pure ASGI: bodies still stream)."""

    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        status = {"code": 500}
        t0 = time.perf_counter()
        given = dict(scope["headers"]).get(b"x-request-id", b"").decode("latin-1")
        request_id = given if _REQUEST_ID.fullmatch(given) else uuid.uuid4().hex
        scope.setdefault("state", {})["request_id"] = request_id

        async def capture(message: Message) -> None:
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
                message["headers"] = [
                    *message.get("headers", []),
                    (b"x-request-id", request_id.encode()),
                ]
            await send(message)

        try:
            await self.app(scope, receive, capture)
        finally:
            route = scope.get("route")
            path = getattr(route, "path", None) or "unmatched"
            seconds = time.perf_counter() - t0
            self.metrics.requests.labels(route=path, status=str(status["code"])).inc()
            self.metrics.request_seconds.labels(route=path).observe(seconds)
            if access_log.isEnabledFor(logging.INFO):
                client = scope.get("client")
                access_log.info(
                    json.dumps(
                        {
                            "time": datetime.now(UTC).isoformat(timespec="milliseconds"),
                            "request_id": request_id,
                            "method": scope.get("method"),
                            "path": scope.get("path"),
                            "route": path,
                            "status": status["code"],
                            "ms": round(seconds * 1e3, 3),
                            "client": client[0] if client else None,
                        }
                    )
                )
