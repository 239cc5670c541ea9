"""Decoders that cannot be interrupted, run in worker processes with a hard time and memory limit.

DracoPy and OpenImageIO decode in native code that holds the GIL and checks nothing against the
request: a progressive JPEG of 1,000 scans froze the event loop for 41 s, a Draco stream claiming
60M points took 2.1 GiB before it could be refused, and a native crash would take the server with
it. Here each decode runs in one of a few worker processes (pebble's ProcessPool, a maintained
pool that kills and replaces a worker whose task passes its timeout or that dies), under:

* a timeout: the request's time left (renderer.budget), so a runaway decode ends with its request;
* a memory limit: the child's address space may grow by the request's remaining budget and a
  little slack (RLIMIT_AS, set for each task), so it cannot take the machine's memory;
* its own death: a native crash (SIGSEGV, abort) costs that one request a 422 naming the field,
  and the pool starts a fresh worker for the next.

The service starts one sandbox for its lifetime (`start`, `stop`); without one (the command line,
batch, the library's tests) the same functions run in-process, with the same budget checks.
Children are forked from a forkserver that imported the decoders already, so a replaced worker is
ready in about 50 ms.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import CancelledError
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from renderer import budget
from renderer.errors import LimitError, MeshError, SceneError

log = logging.getLogger("toonlit.sandbox")
T = TypeVar("T")
Loc = tuple[str | int, ...]
# address space a task may use beyond the worker's own, besides the request's budget: the
# decoders' working buffers and the pickled answer
SLACK_BYTES = 256 << 20
# the modules a worker forks with imported (renderer.sandbox_child imports the decoders)
PRELOAD = ["renderer.sandbox_child"]


class DecoderCrashed(MeshError):
    """A decoder's process died (a native crash) on this input."""


# a decode's own time limit, well below the render timeout: a slow image costs its request a
# 422 after this long, and the worker is free again for everyone else
DECODE_TIMEOUT = 10.0


class Sandbox:
    def __init__(self, workers: int = 2, task_timeout: float | None = DECODE_TIMEOUT) -> None:

        self.ctx = multiprocessing.get_context("forkserver")
        self.ctx.set_forkserver_preload(PRELOAD)
        self.workers = workers
        self.task_timeout = task_timeout
        # each owner (an API key, else a client address; renderer.budget.Budget.owner) takes
        # at most all the workers but one: two slow images of one client left another
        # client's small one waiting out the whole render timeout
        self.share = max(workers - 1, 1)
        self._in_use: dict[str, int] = {}
        self._turns = threading.Condition()
        self.pool = self._pool()
        self._renewing = threading.Lock()
        self.crashes = 0
        self.timeouts = 0
        self.renewed = 0

    def _pool(self) -> Any:
        import os

        import pebble

        from renderer import sandbox_child

        return pebble.ProcessPool(
            max_workers=self.workers,
            context=self.ctx,
            initializer=sandbox_child.bound_to,
            initargs=(os.getpid(),),
        )

    def _renew(self, broken: Any) -> None:
        """A fresh pool for a broken one: pebble gives up on a pool whose worker died holding
        no task (killed between tasks, say by the kernel's OOM killer), and every later call
        would fail."""

        with self._renewing:
            if self.pool is broken:
                self.pool = self._pool()
                self.renewed += 1
        broken.stop()

    def run(self, fn: Callable[..., T], args: tuple[Any, ...], *, loc: Loc, what: str) -> T:
        """fn(*args) in a worker, under the running request's time left and remaining memory."""
        for attempt in range(2):
            pool = self.pool
            try:
                return self._run_in(pool, fn, args, loc=loc, what=what)
            except BrokenProcessPool:
                self._renew(pool)
                if attempt:
                    raise DecoderCrashed(f"{what}: the decoder's processes failed", loc) from None
        raise AssertionError("unreachable")

    def _run_in(
        self, pool: Any, fn: Callable[..., T], args: tuple[Any, ...], *, loc: Loc, what: str
    ) -> T:

        b = budget.current()
        with self._turn(b, what):
            return self._schedule(pool, fn, args, b, loc=loc, what=what)

    @contextlib.contextmanager
    def _turn(self, b: budget.Budget, what: str) -> Iterator[None]:
        """Waits (until the request's deadline) while the request's owner holds its share of
        the workers."""
        owner = b.owner
        with self._turns:
            while self._in_use.get(owner, 0) >= self.share:
                left = b.seconds_left()
                if left is not None and left <= 0:
                    raise TimeoutError(f"{what} waited for a decoder past the render timeout")
                self._turns.wait(timeout=0.5 if left is None else min(left, 0.5))
            self._in_use[owner] = self._in_use.get(owner, 0) + 1
        try:
            yield
        finally:
            with self._turns:
                self._in_use[owner] -= 1
                if not self._in_use[owner]:
                    del self._in_use[owner]
                self._turns.notify_all()

    def _schedule(
        self,
        pool: Any,
        fn: Callable[..., T],
        args: tuple[Any, ...],
        b: budget.Budget,
        *,
        loc: Loc,
        what: str,
    ) -> T:
        import pebble

        from renderer import sandbox_child

        remaining = b.remaining()
        allowance = None if remaining is None else remaining + SLACK_BYTES
        left = b.seconds_left()
        # the request's time left, or the decode's own limit when that comes first
        own = self.task_timeout is not None and (left is None or self.task_timeout < left)
        timeout = self.task_timeout if own else left
        try:
            future = pool.schedule(
                sandbox_child.limited, args=(fn, allowance, *args), timeout=timeout
            )
        except RuntimeError as e:  # pebble's word for a pool in its error state
            raise BrokenProcessPool(str(e)) from None
        try:
            # the task's own timeout starts when a worker takes it: wait no longer than the
            # request does either way, and then cancel it (which stops its worker): waiting a
            # second beyond held the CPU pool's threads, and the small renders behind them
            # timed out too
            result: T = future.result(timeout=None if timeout is None else timeout + 0.05)
        except TimeoutError:
            future.cancel()  # its worker is stopped and replaced
            self.timeouts += 1
            if own:
                raise SceneError(
                    loc,
                    f"{what} took longer than the decoder's limit of {self.task_timeout:g} s "
                    "(TOONLIT_DECODE_TIMEOUT)",
                ) from None
            raise TimeoutError(f"{what} passed the render timeout") from None
        except pebble.ProcessExpired as e:
            self.crashes += 1
            log.warning("decoder process died (%s) on %s", e.exitcode, ".".join(map(str, loc)))
            raise DecoderCrashed(
                f"{what}: the decoder crashed on this data (its process exited with "
                f"{e.exitcode}); the data is malformed",
                loc,
            ) from None
        except MemoryError:
            raise LimitError(
                loc,
                f"{what} needs more memory than this request's budget allows "
                f"({b.limit:,} bytes; {budget.SETTING})",
            ) from None
        except CancelledError:  # the pool stopped under the task: the service is shutting down
            raise TimeoutError(f"{what} was cancelled: the service is stopping") from None
        return result

    def stop(self) -> None:
        """Stops every worker now, running decodes included (their requests get errors)."""
        self.pool.stop()
        self.pool.join(timeout=5)


_active: list[Sandbox] = []
_users = [0]  # apps that started it and have not stopped it (tests run several in turn)
_lock = threading.Lock()


def start(workers: int = 2, task_timeout: float | None = DECODE_TIMEOUT) -> Sandbox:
    with _lock:
        if not _active:
            _active.append(Sandbox(workers, task_timeout))
        _users[0] += 1
        return _active[0]


def stop() -> None:
    with _lock:
        _users[0] = max(_users[0] - 1, 0)
        if _active and _users[0] == 0:
            _active.pop().stop()


def active() -> Sandbox | None:
    return _active[0] if _active else None


def call(fn: Callable[..., T], *args: Any, loc: Loc, what: str) -> T:
    """fn(*args) in the sandbox when one runs, else in this process. `fn` raises SceneError
    for bad data; in a worker, a MemoryError past the limit is a 413 naming `loc`."""
    box = active()
    if box is None:
        try:
            return fn(*args)
        except MemoryError:
            raise LimitError(loc, f"{what} needs more memory than is available") from None
    return box.run(fn, args, loc=loc, what=what)
