"""`toonlit serve`: uvicorn with the timeouts a public service needs and a clean exit.

uvicorn (0.57) was kept over hypercorn and granian: it already gives a keep-alive timeout and a
graceful-shutdown timeout, and what it lacks is small to add here: a deadline for a request's
headers. Its keep-alive timer is cancelled by any byte that arrives and re-armed only after a
response, so a client that trickles a request line or headers held its connection forever (200
such connections were all still open after 40 s). The protocol below gives every request's
headers `header_timeout` seconds from the connection's start or the previous response; the
body's deadline is the app's (service.http.limits). uvicorn also re-raises a SIGTERM it drained,
so the process ended with status -15; a drained shutdown here exits 0, as orchestrators expect.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import signal
import threading
from collections.abc import Generator
from typing import Any

import uvicorn
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from service.settings import Settings

log = logging.getLogger("toonlit.server")
_BODY = json.dumps(
    {
        "type": "https://toonlit.dev/problems/request-timeout",
        "title": "Request timeout",
        "status": 408,
        "detail": "the request's headers did not arrive in time",
    }
).encode()
TIMEOUT_408 = (
    b"HTTP/1.1 408 Request Timeout\r\ncontent-type: application/problem+json\r\n"
    b"connection: close\r\ncontent-length: " + str(len(_BODY)).encode() + b"\r\n\r\n" + _BODY
)


class GuardedHttpToolsProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol with a deadline on each request's headers."""

    header_timeout = 10.0  # set from TOONLIT_HEADER_TIMEOUT before the server starts

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._header_timer: asyncio.TimerHandle | None = None
        self._arm_header_timer()

    def _arm_header_timer(self) -> None:
        self._cancel_header_timer()
        self._header_timer = self.loop.call_later(self.header_timeout, self._headers_too_slow)

    def _cancel_header_timer(self) -> None:
        timer = getattr(self, "_header_timer", None)
        if timer is not None:
            timer.cancel()
            self._header_timer = None

    def _headers_too_slow(self) -> None:
        self._header_timer = None
        if self.transport.is_closing():
            return
        busy = self.cycle is not None and not self.cycle.response_complete
        if busy:  # a request in flight: its own deadlines apply
            return
        log.info("closing a connection whose request headers did not arrive in time")
        self.transport.write(TIMEOUT_408)
        self.transport.close()

    def on_headers_complete(self) -> None:
        self._cancel_header_timer()
        super().on_headers_complete()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing():
            self._arm_header_timer()  # the next request's headers, on a kept-alive connection

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_header_timer()
        super().connection_lost(exc)


class CleanExitServer(uvicorn.Server):
    """A server whose drained SIGTERM or SIGINT ends the process with status 0."""

    @contextlib.contextmanager
    def capture_signals(self) -> Generator[None, None, None]:
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        handled = (signal.SIGINT, signal.SIGTERM)
        original = {sig: signal.signal(sig, self.handle_exit) for sig in handled}
        try:
            yield
        finally:
            for sig, handler in original.items():
                signal.signal(sig, handler)
        # unlike uvicorn's own, no re-raise of the captured signal: the drain was clean


def serve(app: Any, *, host: str, port: int, log_level: str, settings: Settings) -> int:
    GuardedHttpToolsProtocol.header_timeout = settings.header_timeout
    # one JSON line a request from toonlit.access (with its X-Request-ID), in place of
    # uvicorn's plain access log
    handler = logging.StreamHandler()
    handler.setFormatter(logging.Formatter("%(message)s"))
    access = logging.getLogger("toonlit.access")
    access.addHandler(handler)
    access.setLevel(getattr(logging, log_level.upper(), logging.DEBUG))  # trace: DEBUG
    access.propagate = False
    config = uvicorn.Config(
        app,
        host=host,
        port=port,
        log_level=log_level,
        http=GuardedHttpToolsProtocol,
        access_log=False,
        timeout_keep_alive=int(settings.keep_alive_timeout),
        # in-flight work past the grace is abandoned; then the process exits
        timeout_graceful_shutdown=int(settings.shutdown_grace),
        # X-Forwarded-For is believed from the proxies named only: uvicorn's own default
        # believes any client on 127.0.0.1, which let a local client pick its address (and
        # so its rate-limit bucket and its line in the access log)
        proxy_headers=bool(settings.trusted_proxies.strip()),
        forwarded_allow_ips=settings.trusted_proxies.strip() or None,
    )
    CleanExitServer(config).run()
    return 0
