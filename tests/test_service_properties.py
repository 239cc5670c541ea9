"""Random scenes through the real HTTP app and GL worker: every answer is a 200 of the asked
form or a 422 problem naming a field, never a 5xx, and the same scene gives the same bytes."""

from __future__ import annotations

import io
import zipfile
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from service.http.app import create_app
from service.settings import Settings
from tests.test_properties import scenes

IMAGES = ["final", "color0", "alpha0", "color1", "alpha1", "texcoord0", "texel0"]
INPUTS = ["prev", "texture", "texture_alpha", "raster", "raster_alpha", "konst", "one", "half"]
ALPHA_INPUTS = ["prev", "texture", "raster", "konst", "one", "half", "zero"]


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    with TestClient(
        create_app(Settings()), raise_server_exceptions=False, base_url="http://localhost"
    ) as c:
        yield c


@st.composite
def stage(draw: st.DrawFn) -> dict[str, Any]:
    out: dict[str, Any] = {
        "raster": draw(st.sampled_from(["pair0", "pair1", "none"])),
        "konst": draw(st.lists(st.integers(0, 255), min_size=4, max_size=4)),
    }
    if draw(st.booleans()):
        out["preset"] = draw(st.sampled_from(["modulate", "replace", "passclr", "decal", "blend"]))
    else:
        out["color"] = {
            **{x: draw(st.sampled_from([*INPUTS, "zero"])) for x in "abcd"},
            "bias": draw(st.sampled_from([0.0, 0.5, -0.5])),
            "scale": draw(st.sampled_from([0.5, 1.0, 2.0, 4.0])),
        }
        out["alpha"] = {x: draw(st.sampled_from(ALPHA_INPUTS)) for x in "abcd"}
    return out


@st.composite
def requests(draw: st.DrawFn) -> tuple[dict[str, Any], str]:
    doc = draw(scenes())
    doc["image"] = {
        "width": draw(st.integers(1, 40)),
        "height": draw(st.integers(1, 40)),
        "cull": draw(st.sampled_from(["none", "back", "front"])),
        "background": draw(st.lists(st.integers(0, 255), min_size=4, max_size=4)),
    }
    doc["stages"] = draw(st.lists(stage(), max_size=3))
    doc["accuracy"] = draw(st.sampled_from(["hardware", "fast", "reference"]))
    doc["lighting_rate"] = draw(st.sampled_from(["vertex", "pixel"]))
    doc["outputs"] = {
        "images": draw(st.lists(st.sampled_from(IMAGES), min_size=1, max_size=3, unique=True)),
        "vertices": draw(st.booleans()),
        "vertex_detail": draw(st.booleans()),
    }
    accept = draw(st.sampled_from(["image/png", "application/json", "application/zip"]))
    return doc, accept


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(requests())
def test_random_requests_answer_200_or_a_named_422_and_repeat_exactly(
    client: TestClient, request_: tuple[dict[str, Any], str]
) -> None:
    doc, accept = request_
    r = client.post("/v1/render", json=doc, headers={"Accept": accept})
    assert r.status_code in (200, 422), r.text
    event(f"status {r.status_code}")
    if r.status_code == 422:
        problem = r.json()
        assert r.headers["content-type"] == "application/problem+json"
        assert problem["errors"] and all(e["msg"] for e in problem["errors"])
        return
    assert r.headers["content-type"] == accept
    if accept == "image/png":
        assert r.content.startswith(b"\x89PNG\r\n\x1a\n")
    elif accept == "application/zip":
        names = zipfile.ZipFile(io.BytesIO(r.content)).namelist()
        assert {f"{n}.png" for n in doc["outputs"]["images"]} <= set(names)
    else:
        body = r.json()
        assert set(body["images"]) == set(doc["outputs"]["images"])
        assert (body["vertices"] is not None) == doc["outputs"]["vertices"]
    again = client.post("/v1/render", json=doc, headers={"Accept": accept})
    if accept == "application/json":  # all but the timings, which are this request's own
        first, second = r.json(), again.json()
        first.pop("timings_ms"), second.pop("timings_ms")
        assert first == second
    else:
        assert again.content == r.content  # same scene, same bytes
