"""PNG encode and texture decode through OpenImageIO, with explicit alpha handling.

OpenImageIO's Python binding reads and writes files only, so each call goes through a private
temporary directory that is removed before the call returns. Alpha is never (un)premultiplied:
`oiio:UnassociatedAlpha = 1` on read and write (research/peers.md finding 10), so a ramp's alpha
reaches ALPHA0/ALPHA1 exactly as stored.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.errors import SceneError

_TMP_ROOT = "/dev/shm" if os.access("/dev/shm", os.W_OK) else None  # RAM-backed when possible


def _oiio() -> Any:
    import OpenImageIO as oiio  # deferred: keeps `import renderer` light

    return oiio


def _sniff(data: bytes) -> str | None:
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return ".png"
    if data[:3] == b"\xff\xd8\xff":
        return ".jpg"
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":  # EXT_texture_webp
        return ".webp"
    return None


def decode_image(
    data: bytes, loc: tuple[str | int, ...], max_size: int = 4096
) -> NDArray[np.uint8]:
    """A PNG, JPEG or WebP as (H, W, 4) uint8, row 0 first; grey and RGB gain opaque alpha."""
    suffix = _sniff(data)
    if suffix is None:
        raise SceneError(loc, "is not a PNG, JPEG or WebP image")
    oiio = _oiio()
    with tempfile.TemporaryDirectory(prefix="toonlit-", dir=_TMP_ROOT) as tmp:
        path = Path(tmp) / f"in{suffix}"
        path.write_bytes(data)
        config = oiio.ImageSpec()
        config.attribute("oiio:UnassociatedAlpha", 1)
        inp = oiio.ImageInput.open(str(path), config)
        if inp is None:
            oiio.geterror()  # cleared: it names the temporary file and the codec's own words
            kind = {".png": "PNG", ".jpg": "JPEG", ".webp": "WebP"}[suffix]
            raise SceneError(loc, f"cannot be decoded as {kind} (malformed or truncated)")
        try:
            spec = inp.spec()
            if spec.width > max_size or spec.height > max_size:
                raise SceneError(
                    loc,
                    f"is {spec.width}x{spec.height}; textures are at most {max_size}x{max_size}",
                )
            pixels = inp.read_image(0, 0, 0, spec.nchannels, "uint8")
        finally:
            inp.close()
    if pixels is None:
        raise SceneError(loc, "cannot be decoded")
    arr = np.asarray(pixels, dtype=np.uint8).reshape(spec.height, spec.width, spec.nchannels)
    if arr.shape[2] == 1:
        arr = np.repeat(arr, 3, axis=2)
    elif arr.shape[2] == 2:  # grey + alpha
        arr = np.concatenate([np.repeat(arr[:, :, :1], 3, axis=2), arr[:, :, 1:]], axis=2)
    if arr.shape[2] == 3:
        arr = np.concatenate([arr, np.full((*arr.shape[:2], 1), 255, np.uint8)], axis=2)
    return np.ascontiguousarray(arr[:, :, :4])


PNG_MODE_ENV = "TOONLIT_PNG"
_png_mode: list[str] = []  # set by set_png_mode (the service's settings), else from the env


def set_png_mode(mode: str) -> None:
    """The PNG mode of every later encode in this process (renderer.png: fast or small)."""
    from renderer.png import PNG_MODES

    if mode not in PNG_MODES:
        raise ValueError(f"{PNG_MODE_ENV}={mode!r}: give one of {', '.join(PNG_MODES)}")
    _png_mode[:] = [mode]


def png_mode() -> str:
    if not _png_mode:
        set_png_mode(os.environ.get(PNG_MODE_ENV, "fast") or "fast")
    return _png_mode[0]


def encode_png(pixels: NDArray[np.uint8], mode: str | None = None) -> bytes:
    """(H, W, C) uint8, row 0 at the top, as PNG bytes: renderer.png's writer in the
    process's mode (fast: ISA-L; small: zlib). Deterministic: same pixels, same bytes."""
    from renderer import png

    chosen = mode or png_mode()
    return png.encode(pixels, "small" if chosen == "small" else "fast")


def encode_pngs(images: Mapping[str, NDArray[np.uint8]]) -> dict[str, bytes]:
    """Several images as PNG bytes, in parallel (renderer.workpool: the deflate releases the
    GIL; with the debug images, 7 at 512x512, 2 cores took 34 ms down to 20 under the encoder
    before). Each image's bytes are what encode_png gives it alone."""
    from renderer.workpool import share

    names = list(images)
    return dict(zip(names, share(lambda n: encode_png(images[n]), names), strict=True))


# an animated PNG's frame time: a turntable at 10 frames a second, looping
APNG_FRAME_MS = 100


def encode_apng(frames: list[NDArray[np.uint8]], frame_ms: int = APNG_FRAME_MS) -> bytes:
    """An animated PNG of RGBA frames, looping. Pillow writes it: OpenImageIO writes no APNG,
    and Pillow is the maintained Python imaging library whose PNG plug-in has written APNG
    (acTL, fcTL, fdAT) since 7.1; its output depends on its zlib alone (deterministic). Pillow
    stores a frame as the rectangle that changed from the one before, and merges identical
    consecutive frames (their times add up). A viewer without APNG support shows the first
    frame. One frame is a plain PNG."""
    import io

    from PIL import Image

    if len(frames) == 1:
        return encode_png(frames[0])
    images = [Image.fromarray(np.ascontiguousarray(f), "RGBA") for f in frames]
    buf = io.BytesIO()
    images[0].save(
        buf,
        format="PNG",
        save_all=True,
        append_images=images[1:],
        duration=frame_ms,
        loop=0,
        disposal=0,
        blend=0,
        default_image=False,
        optimize=False,
        compress_level=6,
    )
    return buf.getvalue()
