"""Cached repeats: a strong ETag for every render answer, 304 to If-None-Match, and an
in-memory cache of recent answers within its byte budget, counted in /metrics."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.http.app import create_app
from service.http.cache import AnswerCache, Cached, none_match
from service.settings import Settings

SCENE: dict[str, Any] = {
    "mesh": {"builtin": "sphere", "detail": 2},
    "image": {"width": 48, "height": 40},
    "lights": [{"kind": "point", "position": [1.0, 2.0, 3.0], "color": [255, 200, 100, 255]}],
}


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        yield c


def _post(c: TestClient, doc: dict[str, Any], **headers: str) -> Any:
    return c.post("/v1/render", json=doc, headers=headers)


def _jobs(c: TestClient) -> int:
    jobs: int = c.app.state.worker.jobs_done  # type: ignore[attr-defined]
    return jobs


def test_the_same_scene_has_the_same_tag_and_any_change_a_new_one(client: TestClient) -> None:
    first = _post(client, SCENE)
    tag = first.headers["etag"]
    assert tag.startswith('"') and tag.endswith('"') and len(tag) > 20  # strong
    # defaults written out resolve to the same scene
    explicit = {**SCENE, "accuracy": "hardware", "lighting_rate": "vertex"}
    assert _post(client, explicit).headers["etag"] == tag
    changes = [
        {**SCENE, "image": {"width": 48, "height": 41}},
        {**SCENE, "lights": [{**SCENE["lights"][0], "color": [255, 200, 101, 255]}]},
        {**SCENE, "mesh": {"builtin": "sphere", "detail": 3}},
        {**SCENE, "outline": {"width": 2.0}},
    ]
    tags = {tag}
    for doc in changes:
        tags.add(_post(client, doc).headers["etag"])
    tags.add(_post(client, SCENE, accept="application/json").headers["etag"])
    assert len(tags) == len(changes) + 2


def test_if_none_match_is_answered_304_without_a_render(client: TestClient) -> None:
    tag = _post(client, SCENE).headers["etag"]
    before = _jobs(client)
    for header in (tag, f"W/{tag}", f'"nope", {tag}'):
        r = _post(client, SCENE, **{"if-none-match": header})
        assert r.status_code == 304 and r.content == b"" and r.headers["etag"] == tag, header
    assert _jobs(client) == before
    assert _post(client, SCENE, **{"if-none-match": '"other"'}).status_code == 200


def test_if_none_match_star_is_412_for_a_render(client: TestClient) -> None:
    # RFC 9110 section 13.1.2: a POST whose If-None-Match: * is false answers 412, and a
    # scene never rendered must not be answered 304
    r = _post(client, {**SCENE, "image": {"width": 12, "height": 12}}, **{"if-none-match": "*"})
    assert r.status_code == 412
    assert r.headers["content-type"] == "application/problem+json"
    assert "If-None-Match" in r.json()["detail"]


def test_the_cache_counts_what_it_holds() -> None:
    """20,000 tiny answers: the cache's count of its bytes is within 25% of what they take
    (tracemalloc), where a flat 256 bytes an entry once counted a third of it."""
    import tracemalloc

    cache = AnswerCache(1 << 30)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for i in range(20_000):
            tag = f'"{i:040d}"'
            cache.put(
                tag,
                Cached(
                    b"x" * 40,
                    "image/png",
                    {"Server-Timing": f"decode;dur=0.{i}", "Toonlit-Warnings": "0"},
                ),
            )
        held = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert 0.75 * held <= cache.bytes <= 1.25 * held, (cache.bytes, held)


def test_a_repeat_is_served_from_the_cache(client: TestClient) -> None:
    doc = {**SCENE, "image": {"width": 50, "height": 30}}
    first = _post(client, doc)
    before = _jobs(client)
    again = _post(client, doc)
    assert again.status_code == 200 and again.content == first.content
    assert again.headers["etag"] == first.headers["etag"]
    assert again.headers["server-timing"].startswith("cache;desc=hit;dur=")
    assert again.headers["toonlit-warnings"] == first.headers["toonlit-warnings"]
    assert _jobs(client) == before  # nothing drawn
    metrics = client.get("/metrics").text
    assert 'toonlit_answer_cache_total{outcome="hit"}' in metrics
    assert 'toonlit_answer_cache_total{outcome="miss"}' in metrics
    assert "toonlit_answer_cache_bytes" in metrics


def test_the_cache_keeps_its_byte_budget() -> None:
    cache = AnswerCache(3 * Cached(b"x" * 1000, "image/png").size)
    for k in range(5):
        cache.put(f'"{k}"', Cached(b"x" * 1000, "image/png"))
        assert cache.bytes <= cache.budget
    assert len(cache) == 3 and cache.get('"0"') is None and cache.get('"4"') is not None
    cache.get('"2"')  # used: now the most recent
    cache.put('"5"', Cached(b"x" * 1000, "image/png"))
    assert cache.get('"2"') is not None and cache.get('"3"') is None
    cache.put('"big"', Cached(b"x" * 10_000, "image/png"))  # larger than the budget
    assert cache.get('"big"') is None and len(cache) == 3


def test_eviction_in_the_service_renders_again() -> None:
    with TestClient(
        create_app(Settings(answer_cache_bytes=6000)), base_url="http://localhost"
    ) as c:
        docs = [{**SCENE, "image": {"width": 40 + k, "height": 40}} for k in range(4)]
        for doc in docs:
            assert _post(c, doc).status_code == 200
        cache = c.app.state.answer_cache  # type: ignore[attr-defined]
        assert 0 < len(cache) < 4 and cache.bytes <= 6000
        before = _jobs(c)
        _post(c, docs[-1])  # the most recent is kept
        assert _jobs(c) == before
        _post(c, docs[0])  # the oldest was dropped: drawn again
        assert _jobs(c) == before + 1


def test_a_zero_budget_keeps_nothing_but_still_answers_304() -> None:
    with TestClient(create_app(Settings(answer_cache_bytes=0)), base_url="http://localhost") as c:
        tag = _post(c, SCENE).headers["etag"]
        before = _jobs(c)
        assert _post(c, SCENE).status_code == 200 and _jobs(c) == before + 1
        assert _post(c, SCENE, **{"if-none-match": tag}).status_code == 304
        assert len(c.app.state.answer_cache) == 0  # type: ignore[attr-defined]


def test_the_uploaded_mesh_is_part_of_the_tag(client: TestClient, assets: Any) -> None:
    import json

    glb = (assets / "BoxTextured.glb").read_bytes()
    scene = json.dumps({"image": {"width": 32, "height": 32}})

    def upload(data: bytes) -> str:
        r = client.post(
            "/v1/render",
            data={"scene": scene},
            files={"mesh": ("m.glb", data, "model/gltf-binary")},
        )
        assert r.status_code == 200, r.text
        tag: str = r.headers["etag"]
        return tag

    other = (assets / "BoxInterleaved.glb").read_bytes()
    assert upload(glb) == upload(glb) != upload(other)


def test_none_match_reads_lists_and_weak_tags() -> None:
    assert none_match('W/"a", "b"', '"a"') and none_match(' "b" ', '"b"')
    assert not none_match(None, '"a"') and not none_match('"ab"', '"a"')
