"""One memory budget and one deadline per request, asked by every decoder before it allocates.

A hostile file is small and claims big: an accessor of 12M elements with no data, a Draco header
of 60M points, 16 images that are one 4096x4096 WebP. Each such count sizes an allocation, so each
is charged here first, in bytes, against the request's budget (TOONLIT_REQUEST_MEMORY_BYTES in the
service), and a charge past it is a LimitError (413) naming the field whose count asked for it.
Charges add up over the request (they are not freed), so the budget also bounds the work: a
thousand morph targets each read at full size pass it long before they pass the CPU's patience.

The budget of the running request is a context variable: the service sets it around one
request's decode (`scope`), and code with none set (the command line, the library's own tests)
gets an unlimited budget with no deadline. Decoded images are kept here per request by content,
so a file that points 16 image entries at one source decodes it once.
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import time
from collections.abc import Iterator
from typing import Any

from renderer.errors import LimitError

Loc = tuple[str | int, ...]
SETTING = "TOONLIT_REQUEST_MEMORY_BYTES"


class Budget:
    """A request's memory budget (bytes; None: unlimited) and deadline (perf_counter seconds;
    None: none)."""

    def __init__(self, limit: int | None = None, deadline: float | None = None) -> None:
        self.limit = limit
        self.deadline = deadline
        self.used = 0
        self._images: dict[tuple[bytes, int], Any] = {}

    def remaining(self) -> int | None:
        return None if self.limit is None else max(self.limit - self.used, 0)

    def charge(self, nbytes: int, loc: Loc, what: str) -> None:
        """Counts `nbytes` that `what` (at field `loc`) is about to allocate; refuses them
        (413) when they would pass the budget."""
        nbytes = max(int(nbytes), 0)
        if self.limit is not None and self.used + nbytes > self.limit:
            raise LimitError(
                loc,
                f"{what} would take {nbytes:,} bytes, past this request's memory budget of "
                f"{self.limit:,} bytes ({self.used:,} already taken; {SETTING})",
            )
        self.used += nbytes

    def check_time(self, what: str) -> None:
        """Past the deadline nobody waits for this work: a TimeoutError frees the thread."""
        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise TimeoutError(f"{what} passed the render timeout")

    def seconds_left(self) -> float | None:
        if self.deadline is None:
            return None
        return max(self.deadline - time.perf_counter(), 0.0)

    def image(self, data: bytes, max_size: int) -> tuple[tuple[bytes, int], Any]:
        """The cache key of an image's bytes, and its decoded pixels if this request decoded
        them already."""
        key = (hashlib.sha256(data).digest(), max_size)
        return key, self._images.get(key)

    def keep_image(self, key: tuple[bytes, int], pixels: Any) -> None:
        self._images[key] = pixels


_current: contextvars.ContextVar[Budget | None] = contextvars.ContextVar(
    "toonlit_budget", default=None
)


def current() -> Budget:
    """The running request's budget; an unlimited one outside any request."""
    return _current.get() or Budget()  # a fresh one: nothing is kept between calls


@contextlib.contextmanager
def scope(budget: Budget) -> Iterator[Budget]:
    """Runs the block under `budget` (this thread's context only)."""
    token = _current.set(budget)
    try:
        yield budget
    finally:
        _current.reset(token)
