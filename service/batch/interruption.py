"""Stopping a batch cleanly: SIGINT (Ctrl-C) or SIGTERM (Kubernetes stopping the pod) asks the run
to stop; the scenes in hand finish, no new one starts, the manifest is written, and the command
prints "interrupted: N done, M left; rerun to resume" instead of a traceback. A second signal
stops at once (the scenes in hand are left as `.partial` folders, which the next run clears)."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(Exception):
    """A second signal: stop now."""


class Interruption:
    def __init__(self) -> None:
        self.asked = threading.Event()
        self.signal: int | None = None

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.asked.is_set():
            raise Interrupted(signal.Signals(signum).name)
        self.signal = signum
        self.asked.set()

    @contextlib.contextmanager
    def installed(self) -> Iterator[Interruption]:
        """The handlers, in the main thread only (elsewhere signals cannot be caught: the
        run then stops only with its process)."""
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        previous = {sig: signal.signal(sig, self._handle) for sig in SIGNALS}
        try:
            yield self
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)


def ignore_in_workers() -> None:
    """A worker process leaves Ctrl-C to its run: it reaches the whole process group, and each
    worker printed its own KeyboardInterrupt traceback. SIGTERM keeps its default: the pool
    stops its workers with it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
