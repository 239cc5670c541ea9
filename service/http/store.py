"""POST /v1/models: a .glb stored once (service.models) and rendered by its id afterwards;
GET /v1/models/{id} says what is stored, DELETE lets it go. Every model is the tenant's own (the
API key's identity): another tenant's id answers as an unknown one."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Request
from fastapi.responses import JSONResponse, Response
from starlette.datastructures import UploadFile

from renderer import budget
from renderer.errors import MeshError
from service.http.deps import settings_dependency
from service.http.errors import Problem, model_not_stored
from service.http.limits import media_type, mesh_of, parse_form, read_body
from service.http.security import tenant_of
from service.models import PREFIX, ModelStore
from service.settings import Settings, mesh_limits

router = APIRouter()


def check_glb(data: bytes, settings: Settings, memory: budget.Process | None = None) -> None:
    """The model is a GLB whose container, buffers and extensions load within the limits,
    with only embedded data (refused as a 422 naming the glTF field); its meshes are decoded
    by the first render that names it."""
    from renderer.gltf import open_gltf, parse_glb

    limits = mesh_limits(settings)
    with budget.Budget(settings.request_memory_bytes, process=memory) as spent, budget.scope(spent):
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
        await asyncio.get_running_loop().run_in_executor(
            pool, check_glb, data, settings, request.app.state.memory
        )
    except MeshError as e:
        raise Problem(
            422,
            "Invalid model",
            str(e),
            [{"loc": list(e.loc), "msg": e.msg}],
            slug="invalid-model",
        ) from None
    ident = store.put(tenant_of(request), data)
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
                "multipart needs a 'mesh' part: the .glb (model/gltf-binary), a .gltf "
                "(model/gltf+json) with its files as parts, or a zip of them",
                [{"loc": ["mesh"], "msg": "missing"}],
                slug="invalid-request",
            )
        return await mesh_of(form, part, settings, strict=False)
    finally:
        await form.close()


ID_PATTERN = "^" + PREFIX + "[0-9a-f]{64}$"


def _not_stored(ident: str) -> Problem:
    return model_not_stored(
        ident,
        ["path", "id"],
        "never uploaded, deleted, or let go to keep TOONLIT_MODEL_STORE_BYTES",
    )


# what GET and DELETE /v1/models/{id} answer beside their own success
_BY_ID: dict[int | str, dict[str, Any]] = {
    401: {"description": "An API key is needed (TOONLIT_API_KEYS)"},
    404: {"description": "Not stored (or another API key's)"},
    422: {"description": "Not a model id"},
}


def _checked_id(ident: str) -> str:
    import re

    if not re.fullmatch(ID_PATTERN, ident):
        raise Problem(
            422,
            "Invalid request",
            f"a model id is {PREFIX} and 64 lowercase hex digits, not {ident[:80]!r}",
            [{"loc": ["path", "id"], "msg": "not a model id"}],
            slug="invalid-request",
        )
    return ident


@router.get(
    "/v1/models/{id}",
    summary="What the store holds for a model id: its bytes and its decoded mesh's",
    responses={
        200: {"description": "the model's id, bytes, decoded_bytes and stored_at"},
        **_BY_ID,
    },
)
async def model_info(request: Request, id: str) -> JSONResponse:
    store: ModelStore = request.app.state.model_store
    info = store.info(tenant_of(request), _checked_id(id))
    if info is None:
        raise _not_stored(id)
    return JSONResponse(info)


@router.delete(
    "/v1/models/{id}",
    summary="Let a stored model go",
    status_code=204,
    responses={204: {"description": "deleted"}, **_BY_ID},
)
async def delete_model(request: Request, id: str) -> Response:
    store: ModelStore = request.app.state.model_store
    if not store.delete(tenant_of(request), _checked_id(id)):
        raise _not_stored(id)
    return Response(status_code=204)
