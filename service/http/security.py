"""Access control, opt-in and conventional: API keys as bearer tokens, a rate limit per key or
address (the `limits` library's moving window), cross-origin requests refused unless their origin
is allowed, and security headers on every answer. A pure ASGI middleware: bodies still stream.
"""

from __future__ import annotations

import hmac
import json
import logging
import math
import time
from pathlib import Path
from typing import Any

from limits import RateLimitItem, parse
from limits.storage import MemoryStorage
from limits.strategies import MovingWindowRateLimiter
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.settings import Settings, comma_list

log = logging.getLogger("toonlit.security")
# open without a key: probes, and the page's own files (its API calls still need a key)
OPEN_PATHS = (
    "/healthz",
    "/readyz",
    "/",
    "/v1/demo-scene",
    "/v1/stage-presets",
    "/v1/look-defaults",
    "/v1/demo-model",
)
# the page loads nothing from elsewhere; its images are data: URLs, its download a blob:
PAGE_CSP = (
    "default-src 'self'; img-src 'self' data: blob:; style-src 'self'; script-src 'self'; "
    "connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; "
    "frame-ancestors 'none'"
)
# Swagger UI (TOONLIT_DOCS) is FastAPI's page over a CDN's scripts and styles
DOCS_CSP = (
    "default-src 'self'; img-src 'self' data: https://fastapi.tiangolo.com; "
    "style-src 'self' https://cdn.jsdelivr.net; script-src 'self' 'unsafe-inline' "
    "https://cdn.jsdelivr.net; frame-ancestors 'none'"
)
# answered whatever the Host: kubelet's probes name the pod's address
PROBE_PATHS = ("/healthz", "/readyz")
# where the middleware leaves the caller's key identity for the routes (request.state)
TENANT = "toonlit_tenant"


def tenant_of(request: Any) -> str:
    """The caller's key identity that the middleware left (TENANT); "" for the open service."""
    return getattr(request.state, TENANT, None) or ""


def allowed_hosts(setting: str) -> list[str]:
    return [h.lower() for h in comma_list(setting)]


def host_name(host: str) -> str:
    """A Host header's name without its port: `[::1]:8000` -> `[::1]`, `a.b:80` -> `a.b`."""
    host = host.strip().lower()
    if host.startswith("["):
        end = host.find("]")
        return host[: end + 1] if end > 0 else host
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


def host_allowed(host: str, allowed: list[str]) -> bool:
    name = host_name(host)
    if not name:
        return False
    for entry in allowed:
        if entry == "*" or entry == name:
            return True
        if entry.startswith("*.") and name.endswith(entry[1:]) and len(name) > len(entry) - 1:
            return True
    return False


HEADERS = [
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"x-frame-options", b"DENY"),
]


def load_keys(settings: Settings) -> list[bytes]:
    keys = comma_list(settings.api_keys)
    if settings.api_key_file:
        lines = Path(settings.api_key_file).read_text().splitlines()
        keys += [k.strip() for k in lines if k.strip() and not k.lstrip().startswith("#")]
    return [k.encode() for k in keys]


def _problem(status: int, title: str, detail: str, headers: list[tuple[bytes, bytes]]) -> Any:
    body = json.dumps(
        {
            "type": "https://toonlit.dev/problems/" + title.lower().replace(" ", "-"),
            "title": title,
            "status": status,
            "detail": detail,
        }
    ).encode()
    return status, [(b"content-type", b"application/problem+json"), *headers], body


class SecurityMiddleware:
    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.keys = load_keys(settings)
        self.metrics_need_key = settings.metrics_require_key
        self.origins = {o.rstrip("/") for o in comma_list(settings.cors_origins)}
        self.limit: RateLimitItem | None = (
            parse(settings.rate_limit) if settings.rate_limit else None
        )
        self.limiter = MovingWindowRateLimiter(MemoryStorage()) if self.limit else None
        self.hosts = allowed_hosts(settings.allowed_hosts)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path: str = scope.get("path", "")
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        refusal = self._refusal(scope, path, headers)
        if refusal is not None:
            status, extra, body = refusal
            await send(
                {"type": "http.response.start", "status": status, "headers": [*extra, *HEADERS]}
            )
            await send({"type": "http.response.body", "body": body})
            return
        csp = (DOCS_CSP if path in ("/docs", "/redoc") else PAGE_CSP).encode()

        async def secured(message: Message) -> None:
            if message["type"] == "http.response.start":
                message["headers"] = [
                    *message.get("headers", []),
                    *HEADERS,
                    (b"content-security-policy", csp),
                ]
            await send(message)

        await self.app(scope, receive, secured)

    def _refusal(self, scope: Scope, path: str, headers: dict[str, str]) -> Any:
        method = scope.get("method", "GET")
        if path not in PROBE_PATHS and not host_allowed(headers.get("host", ""), self.hosts):
            # before the same-origin rule, which trusts Host: a page on a name that an attacker
            # rebinds to this address would otherwise pass as the service's own origin
            shown = headers.get("host", "")[:80] or "(none)"
            return _problem(
                400,
                "Invalid host",
                f"Host {shown!r} is not one this service answers to (TOONLIT_ALLOWED_HOSTS)",
                [],
            )
        origin = headers.get("origin")
        if (
            origin
            and method not in ("GET", "HEAD", "OPTIONS")
            and not self._same_origin(scope, origin, headers)
        ):
            # a cross-site form post needs no preflight, so CORS alone would not stop a page
            # elsewhere from spending this service's CPU through its visitors' browsers
            return _problem(
                403,
                "Cross origin",
                f"requests from {origin} are not allowed (TOONLIT_CORS_ORIGINS)",
                [],
            )
        public = path in OPEN_PATHS or path.startswith("/static/")
        if path == "/metrics":
            public = not self.metrics_need_key
        identity = None
        if self.keys and not public and method != "OPTIONS":
            token = headers.get("authorization", "")
            scheme, _, given = token.partition(" ")
            ok = scheme.lower() == "bearer" and self._known(given.strip().encode())
            if not ok:
                # a wrong key counts against its address's limit: guessing is rate-limited too
                limited = self._over_limit(scope, None)
                if limited is not None:
                    return limited
                given_one = scheme.lower() == "bearer" and bool(given.strip())
                return _problem(
                    401,
                    "Unauthorized",
                    "this API key is not accepted"
                    if given_one
                    else "this service needs an API key: Authorization: Bearer <key>",
                    [(b"www-authenticate", b'Bearer realm="toonlit"')],
                )
            identity = "key:" + hmac.new(b"toonlit", given.strip().encode(), "sha256").hexdigest()
            # the answer cache is kept per key: a hit must not tell one tenant what another
            # rendered (service.http.routes)
            scope.setdefault("state", {})[TENANT] = identity
        if path.startswith("/v1/"):
            return self._over_limit(scope, identity)
        return None

    def _over_limit(self, scope: Scope, identity: str | None) -> Any:
        """A 429 when this key (or, without one, the client's address) is past the rate
        limit; each call counts one request."""
        if self.limit is None or self.limiter is None:
            return None
        client = scope.get("client")
        who = identity or "addr:" + (client[0] if client else "?")
        if self.limiter.hit(self.limit, who):
            return None
        reset = self.limiter.get_window_stats(self.limit, who).reset_time
        wait = max(1, math.ceil(reset - time.time()))
        return _problem(
            429,
            "Too many requests",
            f"the rate limit is {self.limit} (TOONLIT_RATE_LIMIT); retry in {wait} s",
            [(b"retry-after", str(wait).encode())],
        )

    def _known(self, given: bytes) -> bool:
        # every key compared in constant time, and all of them, so the time tells nothing
        found = False
        for key in self.keys:
            found |= hmac.compare_digest(key, given)
        return found

    def _same_origin(self, scope: Scope, origin: str, headers: dict[str, str]) -> bool:
        origin = origin.rstrip("/")
        if origin in self.origins:
            return True
        host = headers.get("host", "")
        scheme = scope.get("scheme", "http")
        return origin == f"{scheme}://{host}"
