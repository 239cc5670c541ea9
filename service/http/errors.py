"""Every error the service answers, as `application/problem+json` (RFC 9457), mapped in one
place. No stack trace ever reaches a client."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import ClientDisconnect

from renderer.errors import LimitError, MemoryBusy, SceneError, StorageFull
from renderer.gl.context import GLUnavailable
from schemas.parse import SceneInvalid
from service.worker import QueueFull, WorkerStopped

log = logging.getLogger("toonlit.errors")
PROBLEM = "application/problem+json"
TYPE_BASE = "https://toonlit.dev/problems/"


class Problem(Exception):
    """An error answer: status, a short title, the detail, and optionally field errors."""

    def __init__(
        self,
        status: int,
        title: str,
        detail: str,
        errors: list[dict[str, Any]] | None = None,
        headers: dict[str, str] | None = None,
        slug: str | None = None,
    ) -> None:
        super().__init__(detail)
        self.status = status
        self.title = title
        self.detail = detail
        self.errors = errors
        self.headers = headers or {}
        self.slug = slug or title.lower().replace(" ", "-")


def problem_response(p: Problem) -> JSONResponse:
    body: dict[str, Any] = {
        "type": TYPE_BASE + p.slug,
        "title": p.title,
        "status": p.status,
        "detail": p.detail,
    }
    if p.errors is not None:
        body["errors"] = p.errors
    return JSONResponse(body, status_code=p.status, media_type=PROBLEM, headers=p.headers)


def _loc(e: dict[str, Any]) -> str:
    return ".".join(str(x) for x in e["loc"]) or "(document)"


def model_not_stored(ident: str, loc: list[str], why: str, then: str = "") -> Problem:
    """The 404 of a model id the caller's store lacks: the same answer, by the same path, for an
    id nobody stored and for another tenant's."""
    return Problem(
        404,
        "Model not stored",
        f"no model {ident} is stored ({why})" + (f": {then}" if then else ""),
        [{"loc": loc, "msg": "not stored"}],
        slug="model-not-stored",
    )


def to_problem(exc: BaseException, *, retry_after: int = 1) -> Problem:
    if isinstance(exc, Problem):
        return exc
    if isinstance(exc, SceneInvalid):
        if exc.malformed:
            return Problem(
                400,
                "Malformed JSON",
                f"the body is not valid JSON: {exc.errors[0]['msg']}",
                exc.errors,
                slug="malformed-json",
            )
        first = exc.errors[0]
        more = f" (and {len(exc.errors) - 1} more)" if len(exc.errors) > 1 else ""
        return Problem(
            422,
            "Invalid scene",
            f"{_loc(first)}: {first['msg']}{more}",
            exc.errors,
            slug="invalid-scene",
        )
    if isinstance(exc, LimitError):
        return Problem(
            413,
            "Scene too large",
            str(exc),
            [{"loc": list(exc.loc), "msg": exc.msg}],
            slug="scene-too-large",
        )
    if isinstance(exc, SceneError):
        return Problem(
            422,
            "Invalid scene",
            str(exc),
            [{"loc": list(exc.loc), "msg": exc.msg}],
            slug="invalid-scene",
        )
    if isinstance(exc, StorageFull):
        return Problem(
            507,
            "Insufficient storage",
            f"{exc}; the service needs room there to decode images",
            headers={"Retry-After": str(retry_after)},
            slug="insufficient-storage",
        )
    if isinstance(exc, MemoryBusy):
        return Problem(
            503,
            "Memory busy",
            str(exc),
            headers={"Retry-After": str(max(retry_after, 2))},
            slug="memory-busy",
        )
    if isinstance(exc, QueueFull):
        return Problem(
            503,
            "Busy",
            f"the render queue is full ({exc}); retry shortly",
            headers={"Retry-After": str(retry_after)},
            slug="busy",
        )
    if isinstance(exc, TimeoutError):
        return Problem(
            503,
            "Render timeout",
            str(exc) or "the render took longer than the timeout",
            headers={"Retry-After": str(retry_after)},
            slug="render-timeout",
        )
    if isinstance(exc, GLUnavailable | WorkerStopped):
        return Problem(
            503,
            "Renderer unavailable",
            str(exc),
            headers={"Retry-After": "5"},
            slug="renderer-unavailable",
        )
    log.error("internal error", exc_info=exc)
    return Problem(
        500,
        "Internal error",
        "the service failed to render this request; it has been logged",
        slug="internal-error",
    )


CLIENT_CLOSED = 499  # nginx's "client closed request": the client left; nobody reads the answer


def allowed_methods(request: Request) -> list[str]:
    from starlette.routing import Match, Route

    probe = {"type": "http", "path": request.url.path, "method": "", "root_path": ""}
    methods: set[str] = set()
    for route in request.app.router.routes:
        if isinstance(route, Route) and route.methods and route.matches(probe)[0] != Match.NONE:
            methods |= route.methods
    return sorted(methods)


def install(app: FastAPI) -> None:
    @app.exception_handler(ClientDisconnect)
    async def _gone(request: Request, exc: ClientDisconnect) -> Response:
        # the client's choice, not the service's fault: one line at info, its own status in
        # the metrics, never "internal error" with a trace
        client = request.client.host if request.client else "a client"
        log.info("%s closed the connection before its request was read", client)
        return Response(status_code=CLIENT_CLOSED)

    @app.exception_handler(Problem)
    async def _problem(request: Request, exc: Problem) -> JSONResponse:
        return problem_response(exc)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        titles = {404: "Not found", 405: "Method not allowed"}
        title = titles.get(exc.status_code, "HTTP error")
        headers = dict(exc.headers or {})
        if exc.status_code == 405:
            # every route of the path, not only the first that matched it (GET and DELETE of
            # /v1/models/{id} are two routes)
            headers["Allow"] = ", ".join(allowed_methods(request))
        return problem_response(Problem(exc.status_code, title, str(exc.detail), headers=headers))

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [{"loc": [str(p) for p in e["loc"]], "msg": e["msg"]} for e in exc.errors()]
        return problem_response(
            Problem(
                422, "Invalid request", "the request is invalid", errors, slug="invalid-request"
            )
        )

    async def _mapped(request: Request, exc: Exception) -> JSONResponse:
        return problem_response(to_problem(exc))

    # the request's faults and the service's known states, each mapped by to_problem
    for kind in (
        SceneInvalid,
        SceneError,
        StorageFull,
        MemoryBusy,
        QueueFull,
        TimeoutError,
        GLUnavailable,
        WorkerStopped,
    ):
        app.add_exception_handler(kind, _mapped)
    # anything else is the service's own fault: a 500 problem, the trace only in the log
    app.add_exception_handler(Exception, _mapped)
