"""The model store (issue 24): POST /v1/models, then `mesh.model` renders the stored .glb by its
id, decoded once; bounded, least recently used first out, a 404 naming the field after."""

from __future__ import annotations

import base64
import hashlib
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.http.app import create_app
from service.settings import Settings
from tests.helpers import toonlit

SCENE = {"image": {"width": 32, "height": 32}}


def _store(client: TestClient, glb: bytes) -> Any:
    return client.post("/v1/models", content=glb, headers={"Content-Type": "model/gltf-binary"})


@pytest.fixture
def duck(assets: Path) -> bytes:
    return (assets / "Duck.glb").read_bytes()


def test_a_stored_model_renders_by_its_id_and_is_decoded_once(duck: bytes) -> None:
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        r = _store(c, duck)
        assert r.status_code == 201, r.text
        ident = r.json()["id"]
        assert ident == "sha256:" + hashlib.sha256(duck).hexdigest()
        assert r.json()["bytes"] == len(duck)
        assert _store(c, duck).json()["id"] == ident  # the same bytes, the same id
        by_id = c.post("/v1/render", json={**SCENE, "mesh": {"model": ident}})
        sent = c.post(
            "/v1/render", json={**SCENE, "mesh": {"glb": base64.b64encode(duck).decode()}}
        )
        assert by_id.status_code == 200 and by_id.content == sent.content
        store = c.app.state.model_store  # type: ignore[attr-defined]
        assert store.decodes == 1
        again = c.post(
            "/v1/render",
            json={**SCENE, "image": {"width": 40, "height": 40}, "mesh": {"model": ident}},
        )
        assert again.status_code == 200
        assert store.decodes == 1  # the second request skipped the decode
        # multipart too, as a stored model's form
        files = {"mesh": ("duck.glb", duck, "model/gltf-binary")}
        assert c.post("/v1/models", files=files).json()["id"] == ident


def test_the_store_is_bounded_and_says_which_model_is_gone(duck: bytes, assets: Path) -> None:
    truck = (assets / "CesiumMilkTruck.glb").read_bytes()
    budget = max(len(duck), len(truck)) + 1000  # room for one model at a time
    with TestClient(
        create_app(Settings(model_store_bytes=budget)), base_url="http://localhost"
    ) as c:
        first = _store(c, duck).json()["id"]
        second = _store(c, truck).json()["id"]
        assert len(c.app.state.model_store) == 1  # type: ignore[attr-defined]
        gone = c.post("/v1/render", json={**SCENE, "mesh": {"model": first}})
        assert gone.status_code == 404
        assert gone.json()["errors"][0]["loc"] == ["mesh", "model"]
        assert first in gone.json()["detail"]
        assert c.post("/v1/render", json={**SCENE, "mesh": {"model": second}}).status_code == 200
        other = "sha256:" + "0" * 64  # an id nobody stored: no model of another id serves it
        assert c.post("/v1/render", json={**SCENE, "mesh": {"model": other}}).status_code == 404


def test_bad_uploads_are_refused_naming_why() -> None:
    with TestClient(create_app(Settings(model_store_bytes=100)), base_url="http://localhost") as c:
        r = _store(c, b"glTF" + b"\0" * 40)
        assert r.status_code == 422 and r.headers["content-type"] == "application/problem+json"
        assert (
            c.post("/v1/models", content=b"x", headers={"Content-Type": "text/plain"}).status_code
            == 415
        )
        big = _store(c, b"glTF" + b"\0" * 400)
        assert big.status_code == 413 and "TOONLIT_MODEL_STORE_BYTES" in big.json()["detail"]
        missing = c.post("/v1/models", files={"other": ("a", b"x", "text/plain")})
        assert missing.status_code == 422
    bad = {"mesh": {"model": "sha256:xyz"}}
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        assert c.post("/v1/render", json=bad).status_code == 422


def test_the_command_line_sends_a_model_id_only_through_a_server(tmp_path: Path) -> None:
    scene = tmp_path / "s.json"
    scene.write_text('{"mesh": {"model": "sha256:' + "a" * 64 + '"}}')
    r = toonlit("render", str(scene), "--out", str(tmp_path / "out"))
    assert r.returncode == 2 and "--server" in r.stderr


def test_a_stored_model_keeps_its_decoded_textures(
    duck: bytes, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Issue 35: the first request naming a textured stored model decodes its base colour;
    the next ones, at other sizes and with other options, take it from the store (no decode),
    and draw what the .glb sent itself draws."""
    import renderer.images as images

    decoded: list[int] = []
    real = images.decode_file

    def counting(data: bytes, *args: Any, **kwargs: Any) -> Any:
        decoded.append(len(data))
        return real(data, *args, **kwargs)

    monkeypatch.setattr(images, "decode_file", counting)
    monkeypatch.setattr(images, "IN_PROCESS_PIXELS", 1 << 30)  # decoded here, where it counts
    look = {"look": {"kind": "cel"}}
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        ident = _store(c, duck).json()["id"]
        first = c.post("/v1/render", json={**SCENE, **look, "mesh": {"model": ident}})
        assert first.status_code == 200, first.text
        assert len(duck) - 1 > max(decoded) > 10_000  # the duck's texture among them
        info = c.get(f"/v1/models/{ident}").json()
        assert info["decoded_bytes"] >= 256 * 256 * 4  # its pixels kept (Duck: 512 px)
        for size in (33, 40):
            scene = {"image": {"width": size, "height": size}, **look}
            before = len(decoded)
            by_id = c.post("/v1/render", json={**scene, "mesh": {"model": ident}})
            assert by_id.status_code == 200, by_id.text
            assert len(decoded) == before, "decoded again"
            sent = c.post(
                "/v1/render", json={**scene, "mesh": {"glb": base64.b64encode(duck).decode()}}
            )
            assert sent.content == by_id.content
