"""POST /v1/export?target=threejs|godot4|godot3: a scene's look as an engine's material (a zip
of the files, README.txt saying what is and is not carried). The scene and its mesh come as for
/v1/render; nothing is drawn."""

from __future__ import annotations

import time
from typing import Annotated

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import Response

from renderer import budget
from service.export import TARGETS, export_files, zip_of
from service.http.deps import settings_dependency
from service.http.errors import Problem
from service.http.limits import parse_request
from service.http.routes import PROBLEMS, REQUEST_BODY, decode_scene, off_loop, owner_of
from service.http.security import tenant_of
from service.settings import Settings

router = APIRouter()


@router.post(
    "/v1/export",
    summary="The scene's look as a three.js or Godot material (a zip); nothing is rendered",
    responses={
        200: {
            "content": {"application/zip": {"schema": {"type": "string", "format": "binary"}}},
            "description": "the engine's files, README.txt, warnings.json when something is "
            "not carried",
        },
        **PROBLEMS,
    },
    openapi_extra=REQUEST_BODY,
)
async def export_route(
    request: Request,
    settings: Annotated[Settings, Depends(settings_dependency)],
    target: Annotated[str, Query(description="threejs, godot4 or godot3")] = "threejs",
) -> Response:
    if target not in TARGETS:
        raise Problem(
            422,
            "Invalid target",
            f"no exporter {target!r}: target is one of {', '.join(TARGETS)}",
            [{"loc": ["query", "target"], "msg": f"one of {', '.join(TARGETS)}"}],
            slug="invalid-scene",
        )
    document, glb = await parse_request(request, settings)
    store = request.app.state.model_store
    tenant = tenant_of(request)
    deadline = time.perf_counter() + settings.render_timeout
    memory = request.app.state.memory
    owner = owner_of(request)

    def job() -> tuple[bytes, list[str]]:
        with budget.Budget(settings.request_memory_bytes, deadline, memory, owner) as spent:
            scene = decode_scene(settings, document, glb, deadline, store, spent, tenant)[0]
        files, warnings = export_files(document, scene, target)
        return zip_of(files), warnings

    body, warnings = await off_loop(request, deadline, job)
    headers = {
        "Content-Disposition": f'attachment; filename="toonlit-{target}.zip"',
        "Toonlit-Warnings": str(len(warnings)),
    }
    return Response(body, media_type="application/zip", headers=headers)
