"""Throughput: the draw's hand-over from the GL thread straight to the CPU pool
(RenderWorker.submit_then), through a real GL context."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from concurrent.futures import CancelledError, ThreadPoolExecutor
from typing import Any

import pytest

from renderer.errors import SceneError
from service.worker import RenderWorker, WorkerStopped


@pytest.fixture(scope="module")
def worker() -> Iterator[RenderWorker]:
    w = RenderWorker(8)
    w.start()
    assert w.ready.wait(30)
    yield w
    w.stop()


@pytest.fixture(scope="module")
def pool() -> Iterator[ThreadPoolExecutor]:
    with ThreadPoolExecutor(2, thread_name_prefix="test-cpu") as p:
        yield p


def test_the_draws_result_goes_from_the_gl_thread_to_the_pool(
    worker: RenderWorker, pool: ThreadPoolExecutor
) -> None:
    def then(drawn: tuple[str, int]) -> tuple[str, int, str]:
        return (*drawn, threading.current_thread().name)

    _, out = worker.submit_then(
        lambda r: (threading.current_thread().name, r.ctx.version_code), then, pool
    )
    gl_thread, version, cpu_thread = out.result(30)
    assert gl_thread.startswith("toonlit-gl-") and version >= 330
    assert cpu_thread.startswith("test-cpu")


def test_an_error_in_the_draw_or_after_it_reaches_the_waiter(
    worker: RenderWorker, pool: ThreadPoolExecutor
) -> None:
    def bad_draw(r: Any) -> None:
        raise SceneError(("textures", 0), "no such texture")

    ran: list[int] = []
    _, out = worker.submit_then(bad_draw, lambda x: ran.append(1), pool)
    with pytest.raises(SceneError, match="no such texture"):
        out.result(30)
    assert ran == []  # nothing is encoded after a failed draw

    def bad_encode(x: Any) -> None:
        raise ValueError("cannot encode")

    _, out = worker.submit_then(lambda r: 1, bad_encode, pool)
    with pytest.raises(ValueError, match="cannot encode"):
        out.result(30)


def test_a_waiter_that_leaves_before_the_draw_takes_the_draw_along(
    worker: RenderWorker, pool: ThreadPoolExecutor
) -> None:
    release = threading.Event()
    busy = worker.submit(lambda r: release.wait(30))
    drawn: list[int] = []
    job, out = worker.submit_then(lambda r: drawn.append(1), lambda x: x, pool)
    try:
        assert out.cancel()
        assert job.future.cancelled()
    finally:
        release.set()
    busy.future.result(30)
    worker.submit(lambda r: None).future.result(30)  # the queue has drained past the job
    assert drawn == []
    with pytest.raises(CancelledError):
        out.result(0)


def test_a_pool_shut_down_answers_worker_stopped(worker: RenderWorker) -> None:
    closed = ThreadPoolExecutor(1)
    closed.shutdown()
    _, out = worker.submit_then(lambda r: 1, lambda x: x, closed)
    with pytest.raises(WorkerStopped):
        out.result(30)
