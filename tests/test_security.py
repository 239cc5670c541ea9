"""Access control through the real app: API keys, rate limits, origins, security headers, the
docs setting, and error texts that name no server path."""

from __future__ import annotations

import base64
import time
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.http.app import create_app
from service.settings import EnvError, Settings

SMALL = {"mesh": {"builtin": "cube"}, "image": {"width": 8, "height": 8}}


@pytest.fixture(scope="module")
def keyed() -> Iterator[TestClient]:
    with TestClient(create_app(Settings(api_keys="alpha, beta", rate_limit="4/second"))) as c:
        yield c


def test_a_missing_or_wrong_key_is_a_401_and_a_right_one_renders(keyed: TestClient) -> None:
    r = keyed.post("/v1/render", json=SMALL)
    assert r.status_code == 401 and r.headers["www-authenticate"].startswith("Bearer")
    assert r.headers["content-type"] == "application/problem+json"
    r = keyed.post("/v1/render", json=SMALL, headers={"Authorization": "Bearer gamma"})
    assert r.status_code == 401
    r = keyed.post("/v1/render", json=SMALL, headers={"Authorization": "Basic alpha"})
    assert r.status_code == 401
    time.sleep(1.1)
    r = keyed.post("/v1/render", json=SMALL, headers={"Authorization": "Bearer beta"})
    assert r.status_code == 200 and r.content.startswith(b"\x89PNG")


def test_probes_and_the_page_stay_open_and_metrics_need_a_key(keyed: TestClient) -> None:
    for path in ("/healthz", "/readyz", "/", "/static/app.js", "/v1/demo-scene"):
        assert keyed.get(path).status_code == 200, path
    assert keyed.get("/metrics").status_code == 401
    assert keyed.get("/metrics", headers={"Authorization": "Bearer alpha"}).status_code == 200


def test_the_rate_limit_answers_429_then_recovers(keyed: TestClient) -> None:
    time.sleep(1.1)
    auth = {"Authorization": "Bearer alpha"}
    codes = [keyed.post("/v1/shader", json=SMALL, headers=auth).status_code for _ in range(6)]
    assert codes[:4] == [200] * 4 and codes[4:] == [429, 429]
    r = keyed.post("/v1/shader", json=SMALL, headers=auth)
    assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1
    # another key has a window of its own
    assert (
        keyed.post("/v1/shader", json=SMALL, headers={"Authorization": "Bearer beta"}).status_code
        == 200
    )
    time.sleep(1.1)
    assert keyed.post("/v1/shader", json=SMALL, headers=auth).status_code == 200


@pytest.fixture(scope="module")
def open_app() -> Iterator[TestClient]:
    with TestClient(create_app(Settings(cors_origins="https://tools.example"))) as c:
        yield c


def test_cross_origin_posts_are_refused_forms_included(open_app: TestClient) -> None:
    for ctype, body in (
        ("application/json", b'{"mesh": {"builtin": "cube"}}'),
        ("multipart/form-data; boundary=x", b"--x--\r\n"),
        ("text/plain", b"{}"),
    ):
        r = open_app.post(
            "/v1/render",
            content=body,
            headers={"Origin": "https://evil.example", "Content-Type": ctype},
        )
        assert r.status_code == 403, (ctype, r.text)
    same = open_app.post("/v1/render", json=SMALL, headers={"Origin": "http://testserver"})
    assert same.status_code == 200
    allowed = open_app.post("/v1/render", json=SMALL, headers={"Origin": "https://tools.example"})
    assert allowed.status_code == 200
    assert allowed.headers["access-control-allow-origin"] == "https://tools.example"
    pre = open_app.options(
        "/v1/render",
        headers={
            "Origin": "https://tools.example",
            "Access-Control-Request-Method": "POST",
            "Access-Control-Request-Headers": "content-type",
        },
    )
    assert pre.status_code == 200


def test_the_page_carries_security_headers(open_app: TestClient) -> None:
    r = open_app.get("/")
    csp = r.headers["content-security-policy"]
    assert "frame-ancestors 'none'" in csp and "script-src 'self'" in csp
    assert r.headers["x-content-type-options"] == "nosniff"
    assert open_app.post("/v1/render", json=SMALL).headers["x-content-type-options"] == "nosniff"


def test_docs_are_off_unless_asked_for(open_app: TestClient) -> None:
    assert open_app.get("/docs").status_code == 404
    assert open_app.get("/openapi.json").status_code == 200
    with TestClient(create_app(Settings(docs=True))) as c:
        assert c.get("/docs").status_code == 200


def test_a_broken_jpeg_names_no_server_path(open_app: TestClient) -> None:
    jpeg = base64.b64encode(b"\xff\xd8\xff\xe0" + b"\x00" * 40).decode()
    doc: dict[str, Any] = {**SMALL, "texgens": [{"source": "uv0"}], "textures": [{"png": jpeg}]}
    r = open_app.post("/v1/render", json=doc)
    assert r.status_code == 422
    assert "/tmp" not in r.text and "toonlit-" not in r.text and "JPEG" in r.text


def test_bad_security_settings_are_refused_at_start(tmp_path: Any) -> None:
    with pytest.raises(EnvError, match="TOONLIT_RATE_LIMIT"):
        Settings.from_env({"TOONLIT_RATE_LIMIT": "lots"})
    with pytest.raises(EnvError, match="TOONLIT_API_KEY_FILE"):
        Settings.from_env({"TOONLIT_API_KEY_FILE": str(tmp_path / "missing")})
    keys = tmp_path / "keys"
    keys.write_text("# the team\nsecret-one\n\nsecret-two\n")
    with TestClient(create_app(Settings(api_key_file=str(keys)))) as c:
        ok = c.post("/v1/shader", json=SMALL, headers={"Authorization": "Bearer secret-two"})
        assert ok.status_code == 200
        assert (
            c.post(
                "/v1/shader", json=SMALL, headers={"Authorization": "Bearer # the team"}
            ).status_code
            == 401
        )
