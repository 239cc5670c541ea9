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
APP = create_app(Settings(max_pixels=128 * 128, max_vertices=20_000, max_triangles=40_000))
_CLIENT = TestClient(APP, raise_server_exceptions=False)
_CLIENT.__enter__()  # the lifespan: the GL worker and the CPU pool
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
