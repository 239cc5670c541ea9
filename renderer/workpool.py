"""One small thread pool for CPU work that releases the GIL (PNG deflate), shared so that the
caller works too: `share` hands items to the pool's helpers and to the calling thread from one
list, so the caller never waits while work remains, a busy pool costs no more than doing the
work alone, and a caller that is itself a pool thread cannot deadlock it."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")

WORKERS = max(1, (os.cpu_count() or 2) - 1)  # the caller works as well
_pool: ThreadPoolExecutor | None = None
_lock = threading.Lock()


def pool() -> ThreadPoolExecutor:
    global _pool
    with _lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(max_workers=WORKERS, thread_name_prefix="toonlit-work")
        return _pool


def share(fn: Callable[[T], R], items: Sequence[T]) -> list[R]:
    """`[fn(x) for x in items]`, the items taken by the caller and up to WORKERS helpers."""
    if len(items) < 2:
        return [fn(x) for x in items]
    pending = list(range(len(items) - 1, -1, -1))
    out: list[R | None] = [None] * len(items)
    lock = threading.Lock()

    def work() -> None:
        while True:
            with lock:
                if not pending:
                    return
                k = pending.pop()
            out[k] = fn(items[k])

    helpers = [pool().submit(work) for _ in range(min(len(items) - 1, WORKERS))]
    work()
    for helper in helpers:
        # A helper still queued has nothing left to do: cancel it rather than wait for it. A
        # share inside a shared item (each of a request's large PNGs deflated in bands) queued
        # helpers behind the very pool thread that waited for them, and the service hung (it
        # would not even exit on SIGTERM). A helper that started finishes its item and sees
        # the list empty.
        if not helper.cancel():
            helper.result()  # re-raises a helper's error
    return out  # type: ignore[return-value]
