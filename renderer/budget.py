"""Memory for the whole process and for each request, asked before every allocation that input
sizes; and one deadline per request.

A hostile file is small and claims big: an accessor of 12M elements with no data, a Draco header
of 60M points, 16 images that are one 4096x4096 WebP. Each such count sizes an allocation, so each
is charged here first, in bytes, against the request's budget (TOONLIT_REQUEST_MEMORY_BYTES in the
service), and a charge past it is a LimitError (413) naming the field whose count asked for it.
Charges add up over the request (they are not freed), so the budget also bounds the work: a
thousand morph targets each read at full size pass it long before they pass the CPU's patience.

Requests together are bounded too: a request's charges are granted by the process (`Process`,
TOONLIT_MEMORY_BYTES: by default the cgroup's memory limit less a margin, else 3 GiB), which
holds what every request in flight, and the model store, has been granted. A charge that fits the
request but not beside the others is MemoryBusy (503 with Retry-After); one larger than the
whole process allows is a LimitError. A request gives its grant back when its answer is sent
(`Budget.close`).

The budget of the running request is a context variable: the service sets it around one
request's decode (`scope`), and code with none set (the library's own tests) gets an unlimited
budget with no deadline. Decoded images are kept here per request by content, so a file that
points 16 image entries at one source decodes it once.
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from renderer.errors import LimitError, MemoryBusy

Loc = tuple[str | int, ...]
SETTING = "TOONLIT_REQUEST_MEMORY_BYTES"
PROCESS_SETTING = "TOONLIT_MEMORY_BYTES"
DEFAULT_PROCESS_BYTES = 3 << 30
# what the process needs beside its grants: the interpreter, numpy, the GL context and driver,
# the answer cache and the heap that glibc keeps (about 250 MiB idle on llvmpipe)
MARGIN_BYTES = 512 << 20


def cgroup_limit(root: Path = Path("/sys/fs/cgroup")) -> int | None:
    """The memory limit of this process's cgroup (v2 memory.max, else v1's limit_in_bytes),
    None where there is none."""
    for path in (root / "memory.max", root / "memory" / "memory.limit_in_bytes"):
        try:
            text = path.read_text().strip()
        except OSError:
            continue
        if text.isdigit() and int(text) < 1 << 60:  # v1 writes a huge number for "none"
            return int(text)
    return None


def default_process_bytes(limit: int | None = None) -> int:
    """TOONLIT_MEMORY_BYTES's default: the cgroup's limit (a pod's memory limit) less a margin
    for what is never charged (a quarter of it, at least MARGIN_BYTES), else 3 GiB."""
    limit = cgroup_limit() if limit is None else limit
    if limit is None:
        return DEFAULT_PROCESS_BYTES
    return max(limit - max(limit // 4, MARGIN_BYTES), limit // 4)


class Process:
    """The process's memory: the bytes granted to work in flight (requests, batch scenes, the
    model store's decoded meshes) against one limit (None: unlimited)."""

    def __init__(self, limit: int | None = None) -> None:
        self.limit = limit
        self.used = 0
        self.peak = 0
        self.refused = 0  # charges that did not fit beside the others (503s)
        self._lock = threading.Lock()

    def take(self, nbytes: int, loc: Loc, what: str, already: int = 0) -> None:
        """Grants `nbytes` to work that holds `already`, or refuses them: LimitError when that
        work could never fit the process, MemoryBusy when it does not fit now."""
        with self._lock:
            if self.limit is not None:
                if already + nbytes > self.limit:
                    raise LimitError(
                        loc,
                        f"{what} would take {nbytes:,} bytes, past the whole process's memory "
                        f"budget of {self.limit:,} bytes ({already:,} already taken; "
                        f"{PROCESS_SETTING})",
                    )
                if self.used + nbytes > self.limit:
                    self.refused += 1
                    raise MemoryBusy(
                        f"{what} would take {nbytes:,} bytes; {self.used:,} of the process's "
                        f"{self.limit:,} are held by work in flight ({PROCESS_SETTING}): retry "
                        "shortly"
                    )
            self.used += nbytes
            self.peak = max(self.peak, self.used)

    def give_back(self, nbytes: int) -> None:
        with self._lock:
            self.used = max(self.used - nbytes, 0)


class Budget:
    """A request's memory budget (bytes; None: unlimited) and deadline (perf_counter seconds;
    None: none); its charges are granted by `process` too, when there is one, until `close`."""

    def __init__(
        self,
        limit: int | None = None,
        deadline: float | None = None,
        process: Process | None = None,
        owner: str = "",
    ) -> None:
        self.limit = limit
        self.deadline = deadline
        self.process = process
        self.owner = owner  # whose request: an API key's identity, else the client's address
        self.used = 0
        self.granted = 0  # what `process` granted and `close` gives back
        self._images: dict[tuple[bytes, int], Any] = {}
        self._digests: dict[int, tuple[bytes, bytes]] = {}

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
        if self.process is not None:
            self.process.take(nbytes, loc, what, already=self.granted)
            self.granted += nbytes
        self.used += nbytes

    def close(self) -> None:
        """The request is answered: what the process granted it goes back (twice is once)."""
        if self.process is not None and self.granted:
            self.process.give_back(self.granted)
        self.granted = 0
        self._images.clear()
        self._digests.clear()

    def __enter__(self) -> Budget:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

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
        known = self._digests.get(id(data))
        digest = known[1] if known is not None and known[0] is data else None
        key = (digest or hashlib.sha256(data).digest(), max_size)
        return key, self._images.get(key)

    def keep_image(self, key: tuple[bytes, int], pixels: Any) -> None:
        self._images[key] = pixels

    def seed_images(
        self,
        images: dict[tuple[bytes, int], Any],
        digests: dict[int, tuple[bytes, bytes]] | None = None,
    ) -> None:
        """Images decoded before this request (a stored model's, kept by the model store and
        charged there): found by `image` as if this request had decoded them. `digests`: the
        sha256 of image bytes known already, by the bytes object (its id, and the object to be
        sure it is that one), so that a stored model's images are not hashed again (1.2 ms of
        a 1024 px texture's PNG)."""
        self._images.update(images)
        self._digests.update(digests or {})

    def decoded_images(self) -> dict[tuple[bytes, int], Any]:
        """Every image this request decoded or was given, by its cache key."""
        return dict(self._images)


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
