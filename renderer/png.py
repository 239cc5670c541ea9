"""The PNG writer of toonlit's answers: our own few chunks (IHDR, IDAT, IEND) around a
maintained deflate. Two modes (TOONLIT_PNG):

* fast (default): ISA-L's deflate (python-isal, pinned: its bytes depend on the ISA-L
  version it bundles) at level 2, rows unfiltered;
* small: zlib's deflate at level 6, rows unfiltered (CPython's zlib module: the system zlib,
  Debian bookworm's 1.2.13 here and in the container image).

Rows are unfiltered: a toon image is flat bands, which deflate packs well as they are; the Sub
and Up filters made the standard scene's image larger at every ISA-L level and slower (bench
notes in docs/accuracy-tiers.md). OpenImageIO, which wrote every PNG before, still reads every texture and
writes nothing else here; it is no longer on the answer's path because it encodes through a
temporary file and libpng's zlib."""

from __future__ import annotations

import struct
import zlib
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from renderer import workpool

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
    """Each row behind its filter byte (0, none), in one packed array: a reversed view (the
    GL readback is bottom-up) is packed by this copy alone."""
    h, w, c = pixels.shape
    raw = np.empty((h, w * c + 1), np.uint8)
    raw[:, 0] = 0
    raw[:, 1:] = pixels.reshape(h, w * c)
    return raw


# Rows are deflated in bands of about this many bytes, each its own raw deflate stream ended by
# a sync flush (the last by the final block), joined into one zlib stream as pigz does: the
# bands run in parallel (both deflates release the GIL), and since the bands depend on the
# image's shape alone, the bytes are the same on any number of cores.
BAND_BYTES = 1024 * 1024


def _adler32_combine(a1: int, a2: int, len2: int) -> int:
    """The Adler-32 of two pieces joined, from each piece's (zlib's adler32_combine: python's
    zlib module does not expose it)."""
    base = 65521
    rem = len2 % base
    s1 = a1 & 0xFFFF
    s2 = (rem * s1) % base
    s1 = (s1 + (a2 & 0xFFFF) + base - 1) % base
    s2 = (s2 + (a1 >> 16) + (a2 >> 16) + base - rem) % base
    return (s2 << 16) | s1


def _band(args: tuple[NDArray[np.uint8], PngMode, bool]) -> tuple[bytes, int, int]:
    """One band of pixel rows as scanlines (each row behind its filter byte, 0: none), raw
    deflated: the copy into scanlines runs in the band's thread too."""
    pixels, mode, last = args
    raw = _scanlines(pixels)
    data = raw.data.cast("B")
    if mode == "fast":
        from isal import isal_zlib

        c = isal_zlib.compressobj(FAST_LEVEL, isal_zlib.DEFLATED, -15)
        body = c.compress(data) + c.flush(isal_zlib.Z_FINISH if last else isal_zlib.Z_SYNC_FLUSH)
        return bytes(body), isal_zlib.adler32(data), len(data)
    z = zlib.compressobj(SMALL_LEVEL, zlib.DEFLATED, -15)
    body = z.compress(data) + z.flush(zlib.Z_FINISH if last else zlib.Z_SYNC_FLUSH)
    return body, zlib.adler32(data), len(data)


def deflate(pixels: NDArray[np.uint8], mode: PngMode) -> bytes:
    """The zlib stream of the image's scanlines, band by band."""
    h, w, c = pixels.shape
    rows = max(1, -(-BAND_BYTES // (w * c + 1)))
    starts = list(range(0, h, rows))
    bands = [(pixels[k : k + rows], mode, k == starts[-1]) for k in starts]
    parts = workpool.share(_band, bands)
    adler = parts[0][1]
    for _, a, n in parts[1:]:
        adler = _adler32_combine(adler, a, n)
    level = 1 if mode == "fast" else 2  # FLEVEL: fast or default compression
    cmf = 0x78  # deflate, 32 KiB window
    flg = level << 6
    flg += 31 - (cmf * 256 + flg) % 31
    return b"".join([bytes([cmf, flg]), *(p[0] for p in parts), adler.to_bytes(4, "big")])


def encode(pixels: NDArray[np.uint8], mode: PngMode = "fast") -> bytes:
    """(H, W, C) uint8, C in 1-4, row 0 at the top, as PNG bytes (8 bits a channel, straight
    alpha); or (H, W, 1) uint16 as 16-bit grey (a sheet's depth map). Deterministic: same
    pixels and mode, same bytes."""
    grey16 = pixels.ndim == 3 and pixels.dtype == np.uint16 and pixels.shape[2] == 1
    if not grey16 and (
        pixels.ndim != 3 or pixels.dtype != np.uint8 or pixels.shape[2] not in COLOUR_TYPE
    ):
        raise ValueError(
            f"PNG needs (H, W, 1-4) uint8 or (H, W, 1) uint16 pixels, got {pixels.shape} "
            f"{pixels.dtype}"
        )
    h, w, c = pixels.shape
    if h < 1 or w < 1:
        raise ValueError(f"PNG needs at least one pixel, got {w}x{h}")
    depth = 8
    if grey16:  # PNG's samples are big-endian: each pixel two bytes of a scanline
        pixels = np.ascontiguousarray(pixels.astype(">u2")).view(np.uint8).reshape(h, w, 2)
        depth, c = 16, 1
    elif pixels.strides[1] != c or pixels.strides[2] != 1:
        pixels = np.ascontiguousarray(pixels)  # rows of packed pixels (a reversed view is fine)
    header = struct.pack(">IIBBBBB", w, h, depth, COLOUR_TYPE[c], 0, 0, 0)
    return b"".join(
        (
            SIGNATURE,
            _chunk(b"IHDR", header),
            _chunk(b"IDAT", deflate(pixels, mode)),
            _chunk(b"IEND", b""),
        )
    )
