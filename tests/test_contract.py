"""Schemathesis over the published OpenAPI document, through the real app and GL worker: every
operation with its standard checks (no server error, every status and content type documented,
answers matching their schemas), seeded and bounded so that it takes about a minute."""

from __future__ import annotations

import hypothesis
import schemathesis
from fastapi.testclient import TestClient

from service.http.app import create_app
from service.settings import Settings

# small images and meshes keep each generated render cheap; the limits are part of what is
# checked (a 413 must be documented like any other status)
# schemathesis calls the app as http://testserver
APP = create_app(
    Settings(
        max_pixels=128 * 128,
        max_vertices=20_000,
        max_triangles=40_000,
        allowed_hosts="testserver,localhost",
    )
)
# POST /v1/models takes a raw .glb: the generated body is sent as the bytes schemathesis makes
# for a binary string, as application/octet-stream would be
schemathesis.serializer.alias("model/gltf-binary", "application/octet-stream")
# Schemathesis calls the app through Starlette's test client, which runs the app's lifespan
# (the GL worker, the CPU pool) around each call
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)


@schema.parametrize()
@hypothesis.settings(
    max_examples=100,
    deadline=None,
    derandomize=True,
    suppress_health_check=list(hypothesis.HealthCheck),
)
def test_the_service_keeps_its_contract(case: schemathesis.Case) -> None:
    case.call_and_validate()


def test_exactly_one_of_is_oneof_in_the_published_schema() -> None:
    components = APP.openapi()["components"]["schemas"]
    assert components["Mesh"]["oneOf"] == [
        {"required": [k]} for k in ("glb", "gltf", "arrays", "builtin", "model")
    ]
    assert {"required": ["material"]} in components["Texture"]["oneOf"]
    # {"mesh": {}} matches none of them, and the service says which it needs
    with TestClient(APP, base_url="http://localhost") as client:
        r = client.post("/v1/render", json={"mesh": {}})
    assert r.status_code == 422 and "exactly one of" in r.text
