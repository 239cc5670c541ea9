"""POST /v1/models: a .glb stored once (service.models) and rendered by its id afterwards."""

from __future__ import annotations

import asyncio
from typing import Annotated

from fastapi import APIRouter, Depends, Request
from fastapi.responses import JSONResponse
from starlette.datastructures import UploadFile

from renderer import budget
from renderer.errors import MeshError
from service.http.deps import settings_dependency
from service.http.errors import Problem
from service.http.limits import media_type, parse_form, read_body
from service.models import ModelStore
from service.settings import Settings, mesh_limits

router = APIRouter()


def check_glb(data: bytes, settings: Settings) -> None:
    """The model is a GLB whose container, buffers and extensions load within the limits,
    with only embedded data (refused as a 422 naming the glTF field); its meshes are decoded
    by the first render that names it."""
    from renderer.gltf import open_gltf, parse_glb

    limits = mesh_limits(settings)
    with budget.scope(budget.Budget(settings.request_memory_bytes)):
        doc, binary = parse_glb(data)
        open_gltf(doc, binary, limits=limits, source="mesh")


@router.post(
    "/v1/models",
    summary="Store a .glb, to render it by its id (mesh.model) without sending it again",
    status_code=201,
    responses={
        201: {"description": "stored: its id (sha256 of its bytes) and size"},
        400: {"description": "Malformed multipart, or a Host this service does not answer to"},
        401: {"description": "An API key is needed (TOONLIT_API_KEYS)"},
        413: {"description": "Over the body limit or the model store's size"},
        415: {"description": "Not model/gltf-binary"},
        422: {"description": "Not a GLB this service can load, naming the glTF field"},
    },
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {
                "model/gltf-binary": {"schema": {"type": "string", "format": "binary"}},
                "multipart/form-data": {
                    "schema": {
                        "type": "object",
                        "required": ["mesh"],
                        "properties": {"mesh": {"type": "string", "format": "binary"}},
                    }
                },
            },
        }
    },
)
async def store_model(
    request: Request, settings: Annotated[Settings, Depends(settings_dependency)]
) -> JSONResponse:
    store: ModelStore = request.app.state.model_store
    media = media_type(
        request,
        ("model/gltf-binary", "multipart/form-data"),
        "model/gltf-binary, or multipart/form-data with a mesh part",
    )
    body = await read_body(request, settings.body_limit, settings.body_timeout)
    data = body if media == "model/gltf-binary" else await _mesh_part(request, body, settings)
    if len(data) > store.budget:
        raise Problem(
            413,
            "Model too large",
            f"the model has {len(data)} bytes; the model store holds {store.budget} "
            "(TOONLIT_MODEL_STORE_BYTES)",
            [{"loc": ["mesh"], "msg": "larger than the model store"}],
            slug="model-too-large",
        )
    pool = request.app.state.cpu_pool
    try:
        await asyncio.get_running_loop().run_in_executor(pool, check_glb, data, settings)
    except MeshError as e:
        raise Problem(
            422,
            "Invalid model",
            str(e),
            [{"loc": list(e.loc), "msg": e.msg}],
            slug="invalid-model",
        ) from None
    ident = store.put(data)
    return JSONResponse(
        {"id": ident, "bytes": len(data)},
        status_code=201,
        headers={"Location": f"/v1/models/{ident}"},
    )


async def _mesh_part(request: Request, body: bytes, settings: Settings) -> bytes:
    form = await parse_form(request, body, settings)
    try:
        part = form.get("mesh")
        if not isinstance(part, UploadFile):
            raise Problem(
                422,
                "Invalid request",
                "multipart needs a 'mesh' part: the .glb (model/gltf-binary)",
                [{"loc": ["mesh"], "msg": "missing"}],
                slug="invalid-request",
            )
        return await part.read()
    finally:
        await form.close()
