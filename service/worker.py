"""The render worker: GL threads (TOONLIT_GL_WORKERS, default 1), each owning its own GL
context; requests queue to them from one queue.

A GL context is current in one thread only (research/peers.md finding 5), so every render runs
in one of these threads, never in Starlette's shared threadpool. The queue is bounded (a full queue answers 503), a
job that outlives the render timeout is abandoned by its request (503) while the worker carries
on, and a context that fails is released and recreated before the job is tried once more.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
import time
import weakref
from collections.abc import Callable
from concurrent.futures import Executor, Future, InvalidStateError
from dataclasses import dataclass, field
from typing import Any, TypeVar

from renderer.envflags import EnvError
from renderer.errors import SceneError
from renderer.gl import GLRenderer
from renderer.gl.context import GLUnavailable

log = logging.getLogger("toonlit.worker")
T = TypeVar("T")


class QueueFull(Exception):
    """The worker's queue is full: try again later."""


class WorkerStopped(Exception):
    """The worker is not running."""


def give(out: Future[Any], value: Any) -> None:
    """`out` resolved with `value`, unless it was cancelled (its waiter left)."""
    with contextlib.suppress(InvalidStateError):
        out.set_result(value)


def fail(out: Future[Any], exc: BaseException) -> None:
    """`out` failed with `exc`, unless it was cancelled (its waiter left)."""
    with contextlib.suppress(InvalidStateError):
        out.set_exception(exc)


def settle(out: Future[Any], done: Future[Any], how: Callable[[Any], Any] | None = None) -> None:
    """`out` settled as `done` was, its result passed through `how` if given."""
    if done.cancelled():
        out.cancel()
    elif (exc := done.exception()) is not None:
        fail(out, exc)
    else:
        try:
            value = done.result() if how is None else how(done.result())
        except BaseException as e:
            fail(out, e)
        else:
            give(out, value)


def cancels(out: Future[Any], inner: Future[Any]) -> None:
    """When `out` is cancelled (its waiter left), `inner` is cancelled too. `inner` is held
    weakly: its callbacks hold `out`, and a strong hold back made a cycle that kept every
    answer's frames until the cyclic GC ran (the server grew by 50-95 MiB under 8 clients,
    against 13 without the cycle)."""
    held = weakref.ref(inner)

    def left(o: Future[Any]) -> None:
        f = held()
        if o.cancelled() and f is not None:
            f.cancel()

    out.add_done_callback(left)


@dataclass
class Job:
    fn: Callable[[GLRenderer], Any]
    future: Future[Any]
    queued_at: float = field(default_factory=time.perf_counter)
    abandoned: bool = False


class RenderWorker:
    def __init__(
        self,
        queue_size: int,
        *,
        ubershader: bool = False,
        workers: int = 1,
        frame_budget: int | None = None,
    ) -> None:
        if workers < 1:
            raise ValueError(f"need at least one GL worker, got {workers}")
        self.queue: queue.Queue[Job | None] = queue.Queue(maxsize=queue_size)
        self.ubershader = ubershader
        self.frame_budget = frame_budget
        self.renderers: list[GLRenderer | None] = [None] * workers
        self.gl_renderer = ""  # the GL renderer's name, once a context exists (cache identity)
        self.ready = threading.Event()
        self.error: str | None = None
        self.contexts_created = 0
        self.jobs_done = 0
        self._count = threading.Lock()
        self._threads = [
            threading.Thread(target=self._run, args=(k,), name=f"toonlit-gl-{k}", daemon=True)
            for k in range(workers)
        ]

    @property
    def renderer(self) -> GLRenderer | None:
        """The first GL thread's renderer (the only one with TOONLIT_GL_WORKERS=1)."""
        return self.renderers[0]

    # ---------------------------------------------------------------------- request side

    def start(self) -> None:
        for t in self._threads:
            t.start()

    def stop(self, timeout: float = 10.0) -> None:
        alive = [t for t in self._threads if t.is_alive()]
        for _ in alive:
            with contextlib.suppress(queue.Full):
                self.queue.put(None, timeout=timeout)
        for t in alive:
            t.join(timeout)

    def submit(self, fn: Callable[[GLRenderer], T]) -> Job:
        if not any(t.is_alive() for t in self._threads):
            raise WorkerStopped("the render worker is not running")
        job = Job(fn, Future())
        try:
            self.queue.put_nowait(job)
        except queue.Full:
            # jobs whose requests timed out wait for a GL thread that may be busy for long:
            # they give their places up to this one
            if not self._drop_abandoned():
                raise QueueFull(f"{self.queue.maxsize} renders are already waiting") from None
            try:
                self.queue.put_nowait(job)
            except queue.Full:
                raise QueueFull(f"{self.queue.maxsize} renders are already waiting") from None
        return job

    def _drop_abandoned(self) -> int:
        """Takes the abandoned jobs out of the queue (their requests answered 503 already);
        returns how many went."""
        q = self.queue
        with q.mutex:
            kept = [j for j in q.queue if j is None or not j.abandoned]
            dropped = len(q.queue) - len(kept)
            if dropped:
                q.queue.clear()
                q.queue.extend(kept)
                q.unfinished_tasks = max(q.unfinished_tasks - dropped, 0)
                q.not_full.notify(dropped)
        return dropped

    def submit_then(
        self, fn: Callable[[GLRenderer], Any], then: Callable[[Any], T], pool: Executor
    ) -> tuple[Job, Future[T]]:
        """`fn` on a GL thread, then `then(its result)` in `pool`, handed over by the GL
        thread itself: the event loop waits for the end alone, instead of waking between the
        two to pass the result on (a hop to the loop and one back to the pool, about 0.5 ms a
        request on 2 cores). The job (to abandon it) and the future of `then`'s result."""
        job = self.submit(fn)
        out: Future[T] = Future()

        def handed(f: Future[Any]) -> None:
            if f.cancelled() or f.exception() is not None or out.cancelled():
                settle(out, f)
                return
            try:
                nxt = pool.submit(then, f.result())
            except RuntimeError as e:  # the pool shut down with the service
                fail(out, WorkerStopped(str(e)))
                return
            nxt.add_done_callback(lambda g: settle(out, g))

        job.future.add_done_callback(handed)
        cancels(out, job.future)  # a waiter that leaves before the draw takes it along
        return job, out

    @property
    def depth(self) -> int:
        return self.queue.qsize()

    # ----------------------------------------------------------------------- worker side

    def _context(self, k: int) -> GLRenderer:
        renderer = self.renderers[k]
        if renderer is None:
            renderer = GLRenderer(ubershader=self.ubershader, frame_budget=self.frame_budget)
            self.renderers[k] = renderer
            self.gl_renderer = renderer.renderer
            with self._count:
                self.contexts_created += 1
            self._test_frame(renderer)
        return renderer

    @staticmethod
    def _test_frame(renderer: GLRenderer) -> None:
        """Readiness: the context must draw a 1x1 frame."""
        from renderer.gl.draw import probe_frame

        probe_frame(renderer)

    def _drop_context(self, k: int) -> None:
        renderer, self.renderers[k] = self.renderers[k], None
        if renderer is not None:
            try:
                renderer.release()
            except Exception:  # a dead context may fail to release; it is dropped anyway
                log.warning("releasing a failed GL context raised", exc_info=True)

    def _run(self, k: int) -> None:
        try:
            self._context(k)
            self.ready.set()
        except (GLUnavailable, EnvError) as e:
            self.error = str(e)
            log.error("no GL context: %s", e)
        while True:
            job = self.queue.get()
            if job is None:
                break
            if job.abandoned or not job.future.set_running_or_notify_cancel():
                continue
            try:
                result = self._attempt(k, job)
            except BaseException as e:
                job.future.set_exception(e)
            else:
                job.future.set_result(result)
                # Drop this frame's hold before waiting for the next job: the job's future
                # and `result` keep the render alive (a 4096x4096 frame's 7 readbacks are
                # 448 MiB), which stayed resident until another request came.
                del result
            del job
            with self._count:
                self.jobs_done += 1
        self._drop_context(k)

    def _attempt(self, k: int, job: Job) -> Any:
        for attempt in (1, 2):
            try:
                renderer = self._context(k)
                self.ready.set()
                self.error = None
                return job.fn(renderer)
            except (SceneError, ValueError):
                raise  # the request's fault: the context is fine
            except Exception as e:
                if attempt == 2:
                    raise
                # a failing context (lost device, released objects): recreate it and retry
                log.warning(
                    "render failed (%s: %s); recreating the GL context", type(e).__name__, e
                )
                self.ready.clear()
                self._drop_context(k)
        raise AssertionError("unreachable")
