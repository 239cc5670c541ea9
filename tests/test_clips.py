"""Clips by name and sheet tags named for a game (issue 35): `animation.name` picks a clip, a
name the model lacks is a 422 that lists its clips, and the sheet's tags are `<clip>_<direction>`
with the direction the character faces on screen."""

from __future__ import annotations

import base64
import io
import json
import zipfile
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.bench.frames import walker_glb
from service.frames.formats import direction_names
from service.http.app import create_app
from service.settings import Settings


@pytest.fixture(scope="module")
def client() -> Any:
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        yield c


def _doc(glb: bytes, **extra: Any) -> dict[str, Any]:
    return {
        "mesh": {"glb": base64.b64encode(glb).decode()},
        "image": {"width": 32, "height": 32, "background": [0, 0, 0, 0]},
        **extra,
    }


def test_a_clip_by_name_renders_as_by_its_index(client: Any, assets: Path) -> None:
    robot = (assets / "RobotExpressive.glb").read_bytes()
    by_name = client.post(
        "/v1/render", json=_doc(robot, animation={"name": "Walking", "time": 0.3})
    )
    by_index = client.post("/v1/render", json=_doc(robot, animation={"index": 10, "time": 0.3}))
    assert by_name.status_code == by_index.status_code == 200, by_name.text[:300]
    assert by_name.content == by_index.content
    other = client.post("/v1/render", json=_doc(robot, animation={"name": "Running", "time": 0.3}))
    assert other.status_code == 200 and other.content != by_name.content


def test_a_missing_clip_name_lists_the_models_clips(client: Any, assets: Path) -> None:
    robot = (assets / "RobotExpressive.glb").read_bytes()
    r = client.post("/v1/render", json=_doc(robot, animation={"name": "Moonwalk"}))
    assert r.status_code == 422 and r.headers["content-type"] == "application/problem+json"
    problem = r.json()
    assert problem["errors"][0]["loc"] == ["animation", "name"]
    assert "'Walking'" in problem["detail"] and "'Dance'" in problem["detail"]
    both = client.post("/v1/render", json=_doc(robot, animation={"name": "Walking", "index": 1}))
    assert both.status_code == 422 and "not both" in both.text


def test_sheet_tags_name_the_clip_and_where_the_character_faces(client: Any, assets: Path) -> None:
    robot = (assets / "RobotExpressive.glb").read_bytes()
    doc = _doc(robot, animation={"name": "Walking", "frames": 2}, turntable={"frames": 8})
    r = client.post("/v1/render", json=doc, headers={"Accept": "application/zip"})
    assert r.status_code == 200, r.text[:300]
    tags = json.loads(zipfile.ZipFile(io.BytesIO(r.content)).read("sheet.json"))["meta"][
        "frameTags"
    ]
    # the turntable from azimuth 0 (the camera on the model's front, +Z) round towards +X
    assert [t["name"] for t in tags] == [
        f"Walking_{d}" for d in ("S", "SW", "W", "NW", "N", "NE", "E", "SE")
    ]
    # the unnamed clip of the walker is clip0, as animation.name may name it too
    walker = walker_glb()
    named = client.post("/v1/render", json=_doc(walker, animation={"name": "clip0", "time": 0.2}))
    indexed = client.post("/v1/render", json=_doc(walker, animation={"time": 0.2}))
    assert named.status_code == 200 and named.content == indexed.content


def test_direction_names_by_count() -> None:
    assert direction_names([0, 90, 180, 270]) == ["S", "W", "N", "E"]
    assert direction_names([0, 180]) == ["S", "N"]
    assert direction_names([22.5 * k for k in range(16)])[:4] == ["S", "SSW", "SW", "WSW"]
    assert direction_names([0, 10]) == ["S0", "S1"]  # two that round to one name stay apart
