"""Metrics: a small Prometheus text-format registry (counters, gauges and histograms with
labels) and the middleware that counts and times every request."""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from collections.abc import Callable

from starlette.types import ASGIApp, Message, Receive, Scope, Send

BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0)


def _labels(labels: dict[str, str]) -> str:
    if not labels:
        return ""
    inner = ",".join(f'{k}="{v}"' for k, v in sorted(labels.items()))
    return "{" + inner + "}"


class Metrics:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.counters: dict[str, dict[tuple[tuple[str, str], ...], float]] = defaultdict(dict)
        self.histograms: dict[str, dict[tuple[tuple[str, str], ...], list[float]]] = defaultdict(
            dict
        )
        self.gauges: dict[str, Callable[[], float]] = {}
        self.help: dict[str, str] = {}

    def inc(self, name: str, help: str, amount: float = 1.0, **labels: str) -> None:
        key = tuple(sorted(labels.items()))
        with self._lock:
            self.help[name] = help
            self.counters[name][key] = self.counters[name].get(key, 0.0) + amount

    def observe(self, name: str, help: str, value: float, **labels: str) -> None:
        key = tuple(sorted(labels.items()))
        with self._lock:
            self.help[name] = help
            h = self.histograms[name].setdefault(key, [0.0] * (len(BUCKETS) + 2))
            for i, bound in enumerate(BUCKETS):
                if value <= bound:
                    h[i] += 1
            h[-2] += 1  # count
            h[-1] += value  # sum

    def gauge(self, name: str, help: str, fn: Callable[[], float]) -> None:
        self.help[name] = help
        self.gauges[name] = fn

    def render(self) -> str:
        out: list[str] = []
        with self._lock:
            for name, series in sorted(self.counters.items()):
                out += [f"# HELP {name} {self.help[name]}", f"# TYPE {name} counter"]
                for key, v in sorted(series.items()):
                    out.append(f"{name}{_labels(dict(key))} {v:g}")
            for hname, hseries in sorted(self.histograms.items()):
                out += [f"# HELP {hname} {self.help[hname]}", f"# TYPE {hname} histogram"]
                for key, h in sorted(hseries.items()):
                    labels = dict(key)
                    for i, bound in enumerate(BUCKETS):
                        out.append(
                            f"{hname}_bucket{_labels({**labels, 'le': f'{bound:g}'})} {h[i]:g}"
                        )
                    out.append(f"{hname}_bucket{_labels({**labels, 'le': '+Inf'})} {h[-2]:g}")
                    out.append(f"{hname}_count{_labels(labels)} {h[-2]:g}")
                    out.append(f"{hname}_sum{_labels(labels)} {h[-1]:.6f}")
        for name, fn in sorted(self.gauges.items()):
            out += [f"# HELP {name} {self.help[name]}", f"# TYPE {name} gauge", f"{name} {fn():g}"]
        return "\n".join(out) + "\n"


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
