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
