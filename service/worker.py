"""The render worker: one thread that owns the GL context; requests queue to it.

A GL context is current in one thread only (research/peers.md finding 5), so every render runs
here, never in Starlette's shared threadpool. The queue is bounded (a full queue answers 503), a
job that outlives the render timeout is abandoned by its request (503) while the worker carries
on, and a context that fails is released and recreated before the job is tried once more.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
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


@dataclass
class Job:
    fn: Callable[[GLRenderer], Any]
    future: Future[Any]
    queued_at: float = field(default_factory=time.perf_counter)
    abandoned: bool = False


class RenderWorker:
    def __init__(self, queue_size: int, *, ubershader: bool = False) -> None:
        self.queue: queue.Queue[Job | None] = queue.Queue(maxsize=queue_size)
        self.ubershader = ubershader
        self.renderer: GLRenderer | None = None
        self.gl_renderer = ""  # the GL renderer's name, once a context exists (cache identity)
        self.ready = threading.Event()
        self.error: str | None = None
        self.contexts_created = 0
        self.jobs_done = 0
        self._thread = threading.Thread(target=self._run, name="toonlit-gl", daemon=True)

    # ---------------------------------------------------------------------- request side

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 10.0) -> None:
        if self._thread.is_alive():
            with contextlib.suppress(queue.Full):
                self.queue.put(None, timeout=timeout)
            self._thread.join(timeout)

    def submit(self, fn: Callable[[GLRenderer], T]) -> Job:
        if not self._thread.is_alive():
            raise WorkerStopped("the render worker is not running")
        job = Job(fn, Future())
        try:
            self.queue.put_nowait(job)
        except queue.Full:
            raise QueueFull(f"{self.queue.maxsize} renders are already waiting") from None
        return job

    @property
    def depth(self) -> int:
        return self.queue.qsize()

    # ----------------------------------------------------------------------- worker side

    def _context(self) -> GLRenderer:
        if self.renderer is None:
            self.renderer = GLRenderer(ubershader=self.ubershader)
            self.gl_renderer = self.renderer.renderer
            self.contexts_created += 1
            self._test_frame(self.renderer)
        return self.renderer

    @staticmethod
    def _test_frame(renderer: GLRenderer) -> None:
        """Readiness: the context must draw a 1x1 frame."""
        from renderer.gl.draw import probe_frame

        probe_frame(renderer)

    def _drop_context(self) -> None:
        renderer, self.renderer = self.renderer, None
        if renderer is not None:
            try:
                renderer.release()
            except Exception:  # a dead context may fail to release; it is dropped anyway
                log.warning("releasing a failed GL context raised", exc_info=True)

    def _run(self) -> None:
        try:
            self._context()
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
                result = self._attempt(job)
            except BaseException as e:
                job.future.set_exception(e)
            else:
                job.future.set_result(result)
                # Drop this frame's hold before waiting for the next job: the job's future
                # and `result` keep the render alive (a 4096x4096 frame's 7 readbacks are
                # 448 MiB), which stayed resident until another request came.
                del result
            del job
            self.jobs_done += 1
        self._drop_context()

    def _attempt(self, job: Job) -> Any:
        for attempt in (1, 2):
            try:
                renderer = self._context()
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
                self._drop_context()
        raise AssertionError("unreachable")
