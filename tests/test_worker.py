"""The render worker through the real app, each test with an app of its own: timeouts, a
full queue, a dead context, what runs on the GL thread, what the worker keeps, several GL
workers and their settings."""

from __future__ import annotations

import base64
import threading
import time
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from service.http.app import create_app
from service.settings import Settings
from tests.helpers import PNG_MAGIC, SMALL, post


def test_render_past_the_timeout_answers_503_and_the_worker_carries_on() -> None:
    big = {
        **SMALL,
        "mesh": {"builtin": "sphere", "detail": 6},
        "image": {"width": 1024, "height": 1024},
    }
    with TestClient(create_app(Settings(render_timeout=0.001)), base_url="http://localhost") as c:
        r = post(c, big)
        assert r.status_code == 503 and "timeout" in r.json()["detail"]
        assert r.headers["retry-after"]
        c.app.state.settings  # noqa: B018 - the app keeps serving
    # the CPU shades every pixel of this one: hundreds of ms, far past 50 ms on any machine
    slow = {**big, "accuracy": "reference", "lighting_rate": "pixel"}
    with TestClient(create_app(Settings(render_timeout=0.05)), base_url="http://localhost") as c:
        worker = c.app.state.worker
        assert post(c, slow).status_code == 503
        done = worker.jobs_done
        ok = None
        for _ in range(50):  # the worker finishes the abandoned job, then serves small ones
            ok = post(c, {**SMALL, "image": {"width": 8, "height": 8}})
            if ok.status_code == 200:
                break
        assert ok is not None and ok.status_code == 200
        assert worker.jobs_done > done


def test_full_queue_answers_503_with_retry_after() -> None:
    with TestClient(create_app(Settings(queue_size=1)), base_url="http://localhost") as c:
        worker = c.app.state.worker
        release = threading.Event()
        worker.submit(lambda r: release.wait(30))  # occupies the worker
        try:
            for _ in range(100):  # wait until the worker took it, then fill the queue's one place
                if worker.depth == 0:
                    break
                time.sleep(0.01)
            last = worker.submit(lambda r: None)
            r = post(c, SMALL)
            assert r.status_code == 503 and r.headers["retry-after"] == "1"
            assert r.json()["title"] == "Busy"
        finally:
            release.set()
        last.future.result(30)  # the queue drains, and the service renders again
        assert post(c, SMALL).status_code == 200


def test_a_dead_context_is_recreated() -> None:
    # no answer cache: the second request must be drawn
    with TestClient(create_app(Settings(answer_cache_bytes=0)), base_url="http://localhost") as c:
        worker = c.app.state.worker
        assert post(c, SMALL).status_code == 200
        worker.submit(lambda r: r.ctx.release()).future.result(10)  # the context dies
        r = post(c, SMALL)
        assert r.status_code == 200 and r.content.startswith(PNG_MAGIC)
        assert worker.contexts_created == 2
        assert c.get("/readyz").status_code == 200


def test_internal_errors_hide_the_trace(monkeypatch: pytest.MonkeyPatch) -> None:
    import service.http.routes as app_module

    def boom(*a: Any, **k: Any) -> Any:
        raise RuntimeError("secret internals /home/x/y.py line 3")

    monkeypatch.setattr(app_module, "finish_render", boom)
    with TestClient(
        create_app(Settings()), raise_server_exceptions=False, base_url="http://localhost"
    ) as c:
        r = post(c, SMALL)
        assert r.status_code == 500
        assert r.headers["content-type"] == "application/problem+json"
        assert "secret" not in r.text and "Traceback" not in r.text


def test_only_the_draw_runs_on_the_gl_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    """Decoding and encoding run in the thread pool, so they overlap other requests' draws."""
    import service.http.routes as app_module

    threads: dict[str, list[str]] = {"decode": [], "encode": []}

    def spy(stage: str, real: Any) -> Any:
        def wrapped(*a: Any, **k: Any) -> Any:
            threads[stage].append(threading.current_thread().name)
            return real(*a, **k)

        return wrapped

    monkeypatch.setattr(app_module, "request_scenes", spy("decode", app_module.request_scenes))
    monkeypatch.setattr(app_module, "finish_render", spy("encode", app_module.finish_render))
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        r = post(c, SMALL)
        assert r.status_code == 200 and r.content.startswith(b"\x89PNG")
        jobs = c.app.state.worker.jobs_done  # type: ignore[attr-defined]
        # not a PNG: refused while decoding, before any GL work is queued
        bad = {**SMALL, "textures": [{"png": base64.b64encode(b"GIF89a....").decode()}]}
        r = post(c, bad)
        assert r.status_code == 422 and "textures" in r.text, r.text
        assert c.app.state.worker.jobs_done == jobs  # type: ignore[attr-defined]
    assert threads["decode"] and threads["encode"]
    assert all(t.startswith("toonlit-cpu") for t in threads["decode"] + threads["encode"])


def test_the_worker_keeps_no_finished_render_alive() -> None:
    """The worker's loop held its last job and result while it waited for the next: a
    4096x4096 answer's 448 MiB of readbacks stayed resident until another request came."""
    import gc
    import weakref

    from service.worker import RenderWorker

    worker = RenderWorker(2)
    worker.start()
    try:
        job = worker.submit(lambda renderer: np.zeros(1 << 20, np.uint8))
        result = job.future.result(timeout=30)
        ref = weakref.ref(result)
        del job, result
        deadline = time.monotonic() + 10
        while worker.jobs_done < 1 and time.monotonic() < deadline:  # counted after the drop
            time.sleep(0.01)
        gc.collect()
        assert ref() is None
        assert worker.jobs_done == 1 and worker.queue.empty()  # no later job freed it
    finally:
        worker.stop()


def test_two_gl_workers_answer_what_one_does() -> None:
    docs = [
        {"mesh": {"builtin": b, "detail": 2}, "image": {"width": 40 + k, "height": 32}}
        for k, b in enumerate(["knot", "torus", "sphere", "cube", "knot", "torus"])
    ]
    answers = {}
    for workers in (1, 2):
        settings = Settings(gl_workers=workers, answer_cache_bytes=0)
        with TestClient(create_app(settings), base_url="http://localhost") as c:
            import concurrent.futures

            with concurrent.futures.ThreadPoolExecutor(4) as pool:
                got = list(pool.map(lambda d: c.post("/v1/render", json=d).content, docs))
            worker = c.app.state.worker  # type: ignore[attr-defined]
            assert sum(r is not None for r in worker.renderers) == workers
            answers[workers] = got
    assert answers[1] == answers[2]


def test_worker_and_budget_settings_are_checked_at_start() -> None:
    for name, value in (
        ("TOONLIT_GL_WORKERS", "0"),
        ("TOONLIT_GL_WORKERS", "17"),
        ("TOONLIT_GL_WORKERS", "two"),
        ("TOONLIT_FRAME_CACHE_BYTES", "-1"),
    ):
        with pytest.raises((ValueError, SystemExit)) as e:
            Settings.from_env({name: value})
        assert name in str(e.value), (name, value)
    assert Settings.from_env({"TOONLIT_GL_WORKERS": "3"}).gl_workers == 3
