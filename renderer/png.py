"""The PNG writer of toonlit's answers: our own few chunks (IHDR, IDAT, IEND) around a
maintained deflate. Two modes (TOONLIT_PNG):

* fast (default): ISA-L's deflate (python-isal, pinned: its bytes depend on the ISA-L
  version it bundles) at level 2, rows unfiltered;
* small: zlib's deflate at level 6, rows unfiltered (CPython's zlib module: the system zlib,
  Debian bookworm's 1.2.13 here and in the container image).

Rows are unfiltered: a toon image is flat bands, which deflate packs well as they are; the Sub
and Up filters made the standard scene's image larger at every ISA-L level and slower (bench
notes in the README). OpenImageIO, which wrote every PNG before, still reads every texture and
writes nothing else here; it is no longer on the answer's path because it encodes through a
temporary file and libpng's zlib."""

from __future__ import annotations

import struct
import zlib
from typing import Literal

import numpy as np
from numpy.typing import NDArray

PngMode = Literal["fast", "small"]
PNG_MODES: tuple[PngMode, ...] = ("fast", "small")
SIGNATURE = b"\x89PNG\r\n\x1a\n"
COLOUR_TYPE = {1: 0, 2: 4, 3: 2, 4: 6}  # channels -> grey, grey+alpha, RGB, RGBA
FAST_LEVEL = 2  # ISA-L 0-3: level 2 gave the bytes of level 3 at the time of level 1
SMALL_LEVEL = 6


def _chunk(kind: bytes, data: bytes) -> bytes:
    return (
        struct.pack(">I", len(data))
        + kind
        + data
        + struct.pack(">I", zlib.crc32(data, zlib.crc32(kind)) & 0xFFFFFFFF)
    )


def _scanlines(pixels: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Each row behind its filter byte (0, none), in one packed array: a strided view (the GL
    readback is bottom-up) is packed by this copy alone."""
    h, w, c = pixels.shape
    raw = np.empty((h, w * c + 1), np.uint8)
    raw[:, 0] = 0
    raw[:, 1:] = pixels.reshape(h, w * c) if pixels.flags.c_contiguous else pixels.reshape(h, -1)
    return raw


def deflate(data: memoryview | bytes, mode: PngMode) -> bytes:
    """The zlib stream of `data` in the mode's library and level."""
    if mode == "fast":
        from isal import isal_zlib

        return bytes(isal_zlib.compress(data, FAST_LEVEL))
    return zlib.compress(data, SMALL_LEVEL)


def encode(pixels: NDArray[np.uint8], mode: PngMode = "fast") -> bytes:
    """(H, W, C) uint8, C in 1-4, row 0 at the top, as PNG bytes (8 bits a channel, straight
    alpha). Deterministic: same pixels and mode, same bytes."""
    if pixels.ndim != 3 or pixels.dtype != np.uint8 or pixels.shape[2] not in COLOUR_TYPE:
        raise ValueError(f"PNG needs (H, W, 1-4) uint8 pixels, got {pixels.shape} {pixels.dtype}")
    h, w, c = pixels.shape
    if h < 1 or w < 1:
        raise ValueError(f"PNG needs at least one pixel, got {w}x{h}")
    if pixels.strides[1] != c or pixels.strides[2] != 1:
        pixels = np.ascontiguousarray(pixels)  # rows of packed pixels (a reversed view is fine)
    raw = _scanlines(pixels)
    header = struct.pack(">IIBBBBB", w, h, 8, COLOUR_TYPE[c], 0, 0, 0)
    return b"".join(
        (
            SIGNATURE,
            _chunk(b"IHDR", header),
            _chunk(b"IDAT", deflate(raw.data, mode)),
            _chunk(b"IEND", b""),
        )
    )
