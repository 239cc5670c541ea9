"""Throughput: the draw's hand-over from the GL thread straight to the CPU pool
(RenderWorker.submit_then), and the driver's calls made with the GIL released
(renderer.gl.released), each through a real GL context."""

from __future__ import annotations

import ctypes
import gc
import threading
import time
import weakref
from collections.abc import Iterator
from concurrent.futures import CancelledError, ThreadPoolExecutor
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest

from renderer.errors import SceneError
from renderer.gl import GLRenderer, released
from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from service.worker import RenderWorker, WorkerStopped
from tests.conftest import EXAMPLES
from tests.golden import golden_scenes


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


@contextmanager
def occupied(worker: RenderWorker) -> Iterator[None]:
    """The GL thread kept busy until the block ends; then the queue drained past whatever
    the block queued."""
    release = threading.Event()
    busy = worker.submit(lambda r: release.wait(30))
    try:
        yield
    finally:
        release.set()
        busy.future.result(30)
        worker.submit(lambda r: None).future.result(30)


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
    drawn: list[int] = []
    with occupied(worker):
        job, out = worker.submit_then(lambda r: drawn.append(1), lambda x: x, pool)
        assert out.cancel()
        assert job.future.cancelled()
    assert drawn == []
    with pytest.raises(CancelledError):
        out.result(0)


def test_a_handed_over_draw_is_freed_without_the_cyclic_gc(
    worker: RenderWorker, pool: ThreadPoolExecutor
) -> None:
    """The draw's future and the answer's must not hold each other: a cycle kept every
    answer's frames (a 4096x4096 one's readbacks are hundreds of MiB) until the cyclic GC."""
    gc.disable()
    try:
        job, out = worker.submit_then(
            lambda r: np.zeros(1 << 20, np.uint8), lambda frames: len(frames), pool
        )
        assert out.result(30) == 1 << 20
        ref = weakref.ref(job.future.result())
        del job, out
        deadline = time.monotonic() + 10
        while ref() is not None and time.monotonic() < deadline:  # the threads let go
            time.sleep(0.01)
        assert ref() is None
    finally:
        gc.enable()


def test_a_pool_shut_down_answers_worker_stopped(worker: RenderWorker) -> None:
    closed = ThreadPoolExecutor(1)
    closed.shutdown()
    _, out = worker.submit_then(lambda r: 1, lambda x: x, closed)
    with pytest.raises(WorkerStopped):
        out.result(30)


def test_released_calls_draw_the_same_bytes_as_moderngl_s(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    assert released.calls() is not None  # EGL's loader gives every entry point here
    docs = golden_scenes()
    knot = docs["outlined_knot"]
    # the screen-space method's surface, mark and ink passes too, with creases
    docs["screen_outline"] = {**knot, "outline": {**knot["outline"], "method": "screen"}}
    docs["creased_hull"] = {**knot, "outline": {**knot["outline"], "crease_angle": 40.0}}
    renderer = GLRenderer()
    try:
        scenes = {
            k: to_render_scene(parse_scene(d, allow_file=True), base_dir=EXAMPLES)
            for k, d in docs.items()
        }
        ours = {k: renderer.render(s).images for k, s in scenes.items()}
        monkeypatch.setattr(released, "calls", lambda: None)  # moderngl's own calls
        theirs = {k: renderer.render(s).images for k, s in scenes.items()}
    finally:
        renderer.release()
    assert ours.keys() == theirs.keys() and len(ours) >= 10
    for name in ours:
        for image in ours[name]:
            assert np.array_equal(ours[name][image], theirs[name][image]), (name, image)


def _longest_stall(renderer: GLRenderer, doc: dict[str, Any]) -> float:
    """The longest a Python thread went without running while `renderer` drew `doc` three
    times, in seconds."""
    s = to_render_scene(parse_scene(doc))
    renderer.render(s)  # compiled and warm
    stamps: list[float] = []
    stop = threading.Event()

    def tick() -> None:
        while not stop.is_set():
            stamps.append(time.perf_counter())

    spinner = threading.Thread(target=tick)
    spinner.start()
    time.sleep(0.05)
    t0 = time.perf_counter()
    for _ in range(3):
        renderer.render(s)
    t1 = time.perf_counter()
    stop.set()
    spinner.join()
    during = np.array([t for t in stamps if t0 <= t <= t1])
    gaps = np.diff(np.concatenate(([t0], during, [t1])))
    return float(gaps.max())


def test_other_threads_run_while_the_driver_draws(monkeypatch: pytest.MonkeyPatch) -> None:
    """A large frame: with moderngl's calls a spinning thread stands still for a good part
    of a render (the GIL is held in the driver); with the released calls its longest wait is
    a fraction of that. Three alternating rounds, the least of each: preemption by other
    processes only lengthens a stall."""
    gl = released.calls()
    assert gl is not None
    # a foreign function made with CFUNCTYPE releases the GIL; PYFUNCTYPE's would not
    assert not type(gl.glFinish)._flags_ & ctypes._FUNCFLAG_PYTHONAPI  # type: ignore[attr-defined]
    doc = {"mesh": {"builtin": "knot", "detail": 4}, "image": {"width": 1536, "height": 1536}}
    renderer = GLRenderer()
    ours, theirs = [], []
    try:
        for _ in range(3):
            ours.append(_longest_stall(renderer, doc))
            with monkeypatch.context() as m:
                m.setattr(released, "calls", lambda: None)
                theirs.append(_longest_stall(renderer, doc))
    finally:
        renderer.release()
    assert min(ours) < 0.5 * min(theirs), (ours, theirs)


def _drawing(worker: RenderWorker, pool: ThreadPoolExecutor, draw: Any) -> Any:
    """A prepare() as the render route's: the scene goes on to be drawn, then 'encoded'."""
    from service.http.routes import Drawing

    def prepare() -> Any:
        job, answer = worker.submit_then(draw, lambda frames: ("result", frames), pool)
        return "document", "tag", "ident", Drawing("scene", job, answer)  # type: ignore[arg-type]

    return prepare


def test_the_loop_hears_once_with_the_finished_answer(
    worker: RenderWorker, pool: ThreadPoolExecutor
) -> None:
    from service.http.routes import one_wake

    outcome, jobs = one_wake(pool, _drawing(worker, pool, lambda r: "frames"))
    assert outcome.result(30) == ("document", "tag", "ident", "scene", ("result", "frames"))
    assert len(jobs) == 1 and jobs[0].future.result(0) == "frames"
    # not modified or cached: settled by the pool thread, nothing drawn
    outcome, jobs = one_wake(pool, lambda: ("document", "tag", "ident", None))
    assert outcome.result(30) == ("document", "tag", "ident", None, None) and jobs == []
    outcome, _ = one_wake(pool, lambda: 1 / 0)  # type: ignore[arg-type, return-value]
    with pytest.raises(ZeroDivisionError):
        outcome.result(30)


def test_a_request_that_leaves_while_its_draw_waits_is_not_drawn(
    worker: RenderWorker, pool: ThreadPoolExecutor
) -> None:
    from service.http.routes import one_wake

    drawn: list[int] = []
    with occupied(worker):
        outcome, jobs = one_wake(pool, _drawing(worker, pool, lambda r: drawn.append(1)))
        deadline = time.monotonic() + 10
        while not jobs and time.monotonic() < deadline:  # prepared, the draw queued
            time.sleep(0.01)
        assert jobs and outcome.cancel()  # the client left, or the deadline passed
        assert jobs[0].future.cancelled()
    assert drawn == []


def test_the_loops_future_keeps_no_frames_alive(
    worker: RenderWorker, pool: ThreadPoolExecutor
) -> None:
    from service.http.routes import one_wake

    gc.disable()
    try:
        outcome, jobs = one_wake(pool, _drawing(worker, pool, lambda r: np.zeros(1 << 20)))
        ref = weakref.ref(outcome.result(30)[4][1])
        del outcome, jobs
        deadline = time.monotonic() + 10
        while ref() is not None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert ref() is None
    finally:
        gc.enable()
