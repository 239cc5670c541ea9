"""Giving freed memory back to the system after a large render."""

from __future__ import annotations

import ctypes
import functools
from typing import Any

# A render this large leaves enough freed heap behind to be worth trimming (about 7 ms for
# 290 MiB); smaller ones skip it.
LARGE_PIXELS = 2048 * 2048
LARGE_VERTICES = 200_000
LARGE_ANSWER_BYTES = 8 << 20


@functools.cache
def _libc() -> Any:
    try:
        libc = ctypes.CDLL("libc.so.6")
        return libc if hasattr(libc, "malloc_trim") else None
    except OSError:  # not glibc (musl, macOS): nothing to call
        return None


def release_free_memory() -> bool:
    """Hand the C heap's free pages back to the system (glibc's malloc_trim). The arrays of
    a large render are freed into glibc's heap, which keeps them: after a 655k-vertex JSON
    answer the service stayed at 626 MiB; trimmed, 339-395 MiB (idle: 177). False where there is
    no glibc."""
    libc = _libc()
    if libc is None:
        return False
    libc.malloc_trim(0)
    return True


def is_large(pixels: int, vertices: int, answer_bytes: int) -> bool:
    return (
        pixels >= LARGE_PIXELS or vertices >= LARGE_VERTICES or answer_bytes >= LARGE_ANSWER_BYTES
    )
