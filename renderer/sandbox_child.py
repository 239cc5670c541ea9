"""What runs inside a sandbox worker (renderer.sandbox): the memory limit, then the decode.

Imported by the forkserver before it forks workers, so the decoders' own imports are paid once.
"""

from __future__ import annotations

import resource
from collections.abc import Callable
from typing import Any

import DracoPy  # noqa: F401  (a dependency, as OpenImageIO is)
import numpy  # noqa: F401  (imported for the workers: every decoder returns arrays)
import OpenImageIO  # noqa: F401


def _address_space() -> int:
    """This process's virtual memory now, bytes (VmSize)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def limited(fn: Callable[..., Any], allowance: int | None, *args: Any) -> Any:
    """fn(*args) with this process's address space allowed to grow by `allowance` bytes at
    most (None: unlimited). Past it, allocation fails: numpy and the decoders raise
    MemoryError, and a decoder that aborts instead ends its process (both end the request)."""
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    soft = resource.RLIM_INFINITY if allowance is None else _address_space() + allowance
    if hard != resource.RLIM_INFINITY and soft != resource.RLIM_INFINITY:
        soft = min(soft, hard)
    resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
    try:
        return fn(*args)
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (hard, hard))


def bound_to(server: int) -> None:
    """A worker's start: it ends with the server that started the sandbox. A SIGKILLed server
    left its decoders running for 30-40 s; now the kernel kills a worker when its parent (the
    forkserver, which exits with the server) dies (PR_SET_PDEATHSIG, Linux), and a watchdog
    that sees `server` gone ends it within half a second elsewhere."""
    import contextlib
    import ctypes
    import os
    import signal
    import threading
    import time

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG

    def watch() -> None:
        while True:
            time.sleep(0.5)
            try:
                os.kill(server, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:
                pass  # alive, as another user

    threading.Thread(target=watch, name="toonlit-server-watch", daemon=True).start()
