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
    with TestClient(
        create_app(Settings(api_keys="alpha, beta", rate_limit="4/second")),
        base_url="http://localhost",
    ) as c:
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
    with TestClient(
        create_app(Settings(cors_origins="https://tools.example")), base_url="http://localhost"
    ) as c:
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
    same = open_app.post("/v1/render", json=SMALL, headers={"Origin": "http://localhost"})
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
    with TestClient(create_app(Settings(docs=True)), base_url="http://localhost") as c:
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
    with TestClient(create_app(Settings(api_key_file=str(keys))), base_url="http://localhost") as c:
        ok = c.post("/v1/shader", json=SMALL, headers={"Authorization": "Bearer secret-two"})
        assert ok.status_code == 200
        assert (
            c.post(
                "/v1/shader", json=SMALL, headers={"Authorization": "Bearer # the team"}
            ).status_code
            == 401
        )


# ------------------------------------------------ hosts, tenants, guessed keys, proxies (issue 23)


def test_only_allowed_hosts_are_answered_before_the_same_origin_rule() -> None:
    settings = Settings(allowed_hosts="localhost,render.example,*.tools.example")
    with TestClient(create_app(settings), base_url="http://localhost") as c:
        # DNS rebinding: the attacker's name resolves here, and Host and Origin agree
        rebound = c.post(
            "/v1/render",
            json=SMALL,
            headers={"Host": "attacker.example", "Origin": "http://attacker.example"},
        )
        assert rebound.status_code == 400 and "TOONLIT_ALLOWED_HOSTS" in rebound.json()["detail"]
        assert rebound.headers["content-type"] == "application/problem+json"
        assert c.get("/", headers={"Host": "attacker.example"}).status_code == 400
        for host in ("localhost:8000", "render.example", "a.tools.example:443"):
            assert c.post("/v1/render", json=SMALL, headers={"Host": host}).status_code == 200
        assert c.get("/", headers={"Host": "tools.example"}).status_code == 400
        # kubelet's probes name the pod's address
        assert c.get("/healthz", headers={"Host": "10.1.2.3:8000"}).status_code == 200
        assert c.get("/readyz", headers={"Host": "10.1.2.3:8000"}).status_code == 200
    with TestClient(create_app(Settings()), base_url="http://[::1]:8000") as c:
        assert c.get("/").status_code == 200  # the loopback names by default


def test_the_answer_cache_is_kept_per_api_key() -> None:
    with TestClient(create_app(Settings(api_keys="alpha,beta")), base_url="http://localhost") as c:
        scene = {**SMALL, "image": {"width": 9, "height": 9}}

        def post(key: str) -> Any:
            return c.post("/v1/render", json=scene, headers={"Authorization": f"Bearer {key}"})

        first = post("alpha")
        assert first.status_code == 200 and "cache;desc=hit" not in first.headers["server-timing"]
        assert "cache;desc=hit" in post("alpha").headers["server-timing"]
        other = post("beta")  # the same scene: the same bytes, but not from alpha's entry
        assert other.content == first.content
        assert "cache;desc=hit" not in other.headers["server-timing"]


def test_wrong_keys_count_against_the_rate_limit() -> None:
    settings = Settings(api_keys="alpha", rate_limit="5/minute")
    with TestClient(create_app(settings), base_url="http://localhost") as c:
        codes = [
            c.post("/v1/render", json=SMALL, headers={"Authorization": f"Bearer k{i}"}).status_code
            for i in range(30)
        ]
    assert codes[:5] == [401] * 5 and set(codes[5:]) == {429}


def test_forwarded_for_is_believed_from_trusted_proxies_only(tmp_path: Any) -> None:
    import json
    import urllib.error
    import urllib.request

    from tests.test_abuse import Serve

    def codes(url: str) -> list[int]:
        out = []
        for i in range(4):
            req = urllib.request.Request(
                url + "/v1/shader",
                data=json.dumps(SMALL).encode(),
                headers={"Content-Type": "application/json", "X-Forwarded-For": f"203.0.113.{i}"},
            )
            try:
                with urllib.request.urlopen(req, timeout=30) as r:
                    out.append(int(r.status))
            except urllib.error.HTTPError as e:
                out.append(int(e.code))
        return out

    plain = Serve(tmp_path, rate_limit="2/minute")
    try:
        # a client behind no proxy cannot pick its address: one bucket for all four
        assert codes(plain.url) == [200, 200, 429, 429]
    finally:
        plain.stop()
    log = plain.log_path.read_text()
    assert "203.0.113." not in log and "127.0.0.1" in log
    proxied = Serve(tmp_path, rate_limit="2/minute", trusted_proxies="127.0.0.1")
    try:
        assert codes(proxied.url) == [200] * 4  # the proxy's word: four clients
    finally:
        proxied.stop()
    assert "203.0.113.3" in proxied.log_path.read_text()
