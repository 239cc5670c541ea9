"""The operational routes: health, readiness, metrics, the demo scene and presets, the
preview page and its static files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import FileResponse, JSONResponse, PlainTextResponse, Response
from prometheus_client import CONTENT_TYPE_LATEST

from renderer.gl.context import jit_mode
from schemas import scene as doc
from service.http.deps import metrics_of, worker_of
from service.http.errors import Problem

STATIC = Path(__file__).resolve().parent.parent / "static"
DEMO_SCENE = Path(__file__).resolve().parent.parent / "demo" / "demo_scene.json"
# the model the preview page opens on, in the cel look (the Milk Truck, examples/models)
DEMO_MODEL = Path(__file__).resolve().parents[2] / "examples" / "models" / "CesiumMilkTruck.glb"
router = APIRouter()


@router.get("/healthz", summary="The process is alive (touches no GL)")
async def healthz() -> dict[str, str]:
    return {"status": "ok"}


@router.get(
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


@router.get("/metrics", summary="Prometheus metrics", response_class=PlainTextResponse)
async def metrics_route(request: Request) -> PlainTextResponse:
    return PlainTextResponse(metrics_of(request).render(), media_type=CONTENT_TYPE_LATEST)


@router.get("/v1/demo-scene", summary="The demo scene the preview page starts from")
async def demo_scene() -> JSONResponse:
    return JSONResponse(json.loads(DEMO_SCENE.read_text()))


@router.get(
    "/v1/demo-model",
    summary="The model the preview page opens on (a .glb), drawn in the cel look",
    response_class=Response,
    responses={200: {"content": {"model/gltf-binary": {}}}, 404: {"description": "no demo model"}},
)
async def demo_model() -> Response:
    if not DEMO_MODEL.is_file():
        raise Problem(404, "Not found", "this installation has no demo model", slug="no-demo-model")
    return Response(DEMO_MODEL.read_bytes(), media_type="model/gltf-binary")


@router.get(
    "/v1/stage-presets",
    summary="Each stage preset's colour and alpha op (a, b, c, d, bias, scale)",
)
async def stage_presets() -> dict[str, dict[str, dict[str, Any]]]:
    ops = {n: doc.stage_ops(doc.Stage.model_validate({"preset": n})) for n in doc.PRESET_OPS}
    return {name: {"color": c, "alpha": a} for name, (c, a) in ops.items()}


@router.get(
    "/v1/look-defaults",
    summary="The look's defaults (schemas/looks.py), as the preview page's Look panel offers them",
)
async def look_defaults() -> dict[str, Any]:
    from schemas import looks

    return {
        "shadow": looks.DEFAULT_SHADOW,
        "light": looks.DEFAULT_LIGHT,
        "demo_colours": [list(c) for c in looks.DEMO_COLOURS],
        "band_edge": looks.BAND_EDGE,
        "look_fields": list(looks.LOOK_FIELDS),
    }


@router.get("/", include_in_schema=False)
async def index() -> FileResponse:
    return FileResponse(STATIC / "index.html", media_type="text/html")


@router.get("/static/{name}", include_in_schema=False)
async def static(name: str) -> FileResponse:
    path = (STATIC / name).resolve()
    if path.parent != STATIC.resolve() or not path.is_file():
        raise Problem(404, "Not found", f"no static file {name!r}")
    return FileResponse(path)
