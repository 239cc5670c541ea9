"""PNG encode and texture decode through OpenImageIO, with explicit alpha handling.

OpenImageIO's Python binding reads and writes files only, so each call goes through a private
temporary directory that is removed before the call returns. Alpha is never (un)premultiplied:
`oiio:UnassociatedAlpha = 1` on read and write (research/peers.md finding 10), so a ramp's alpha
reaches ALPHA0/ALPHA1 exactly as stored.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.errors import SceneError

TMPDIR_ENV = "TOONLIT_TMPDIR"
# decoded in this process, without the sandbox: PNGs of at most this many pixels (a ramp, a
# small texture), whose decode is linear in the pixels and takes milliseconds; every JPEG and
# WebP, and larger PNGs, go to renderer.sandbox, where a pathological one (a progressive JPEG of
# a thousand scans) cannot hold the GIL or outlive its request
IN_PROCESS_PIXELS = 1 << 20


_temp_root: list[str] = []  # set by set_temp_root (the service's settings), else from the env


def set_temp_root(path: str) -> None:
    """The folder of every later decode's temporary files; empty: the system's."""
    _temp_root[:] = [path]


def temp_root() -> str | None:
    """Where the decoder's temporary files go: TOONLIT_TMPDIR, else the system's temporary
    folder (never /dev/shm by surprise: a container's is 64 MiB)."""
    if _temp_root:
        return _temp_root[0] or None
    return os.environ.get(TMPDIR_ENV) or None


def _oiio() -> Any:
    import OpenImageIO as oiio  # deferred: keeps `import renderer` light

    return oiio


# A progressive JPEG's decoder goes over every pixel again for every scan: 1,000 scans of one
# 4096x4096 image took 24 s. Encoders write about 10 (libjpeg's progressive script), so a JPEG
# of more is refused before decoding
MAX_JPEG_SCANS = 64


def check_scans(data: bytes, loc: tuple[str | int, ...]) -> None:
    """Refuses a JPEG of more than MAX_JPEG_SCANS scans. Each scan starts at an SOS marker
    (FF DA); entropy-coded data never holds FF DA, since it stuffs every FF byte with 00."""
    scans = data.count(b"\xff\xda")
    if scans > MAX_JPEG_SCANS:
        raise SceneError(
            loc,
            f"is a JPEG of {scans:,} scans; at most {MAX_JPEG_SCANS} are decoded (each scan "
            "is another pass over every pixel)",
        )


def _folder_prefix() -> str:
    """Temporary folders are named by their process, so that a later one knows whose they are
    (sweep_folders)."""
    return f"toonlit-{os.getpid()}-"


def task_folder() -> str:
    """A decoder's temporary folder, made by this process (which removes it)."""
    root = temp_root()
    try:
        return tempfile.mkdtemp(prefix=_folder_prefix(), dir=root)
    except OSError as e:
        raise _storage(e, root) from None


def sweep_folders(root: str | None = None) -> int:
    """Removes the temporary folders that processes no longer running left in `root` (the
    decoders' folder): a killed service's, say. Returns how many went."""
    where = Path(root or temp_root() or tempfile.gettempdir())
    gone = 0
    for path in where.glob("toonlit-*-*"):
        pid = path.name.split("-")[1]
        if not pid.isdigit() or not path.is_dir() or _alive(int(pid)):
            continue
        shutil.rmtree(path, ignore_errors=True)
        gone += 1
    return gone


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive, and not ours to sweep
        return True
    return True


def _sniff(data: bytes) -> str | None:
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return ".png"
    if data[:3] == b"\xff\xd8\xff":
        return ".jpg"
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":  # EXT_texture_webp
        return ".webp"
    return None


def _png_pixels(data: bytes) -> int | None:
    """Width x height from a PNG's IHDR (always its first chunk), or None."""
    if len(data) < 24 or data[12:16] != b"IHDR":
        return None
    return int.from_bytes(data[16:20], "big") * int.from_bytes(data[20:24], "big")


def decode_image(
    data: bytes, loc: tuple[str | int, ...], max_size: int = 4096
) -> NDArray[np.uint8]:
    """A PNG, JPEG or WebP as (H, W, 4) uint8, row 0 first; grey and RGB gain opaque alpha.
    Within a request (renderer.budget) one source is decoded once however many fields name
    it, its decoded size is charged to the request's budget before its pixels are read, and
    all but small PNGs decode in the sandbox (renderer.sandbox). The array is read-only: it
    may be shared."""
    from renderer import budget, sandbox

    suffix = _sniff(data)
    if suffix is None:
        raise SceneError(loc, "is not a PNG, JPEG or WebP image")
    b = budget.current()
    key, hit = b.image(data, max_size)
    if hit is not None:
        cached: NDArray[np.uint8] = hit
        return cached
    allowance = b.remaining()
    if suffix == ".jpg":
        check_scans(data, loc)
    pixels = _png_pixels(data) if suffix == ".png" else None
    if pixels is not None and pixels <= IN_PROCESS_PIXELS:
        arr = decode_file(data, suffix, loc, max_size, allowance, temp_root())
    else:
        # the folder is this process's, made and removed here whatever the decoder's process
        # did: one killed at its timeout (or dead) left its folder with the whole input behind
        folder = task_folder()
        try:
            arr = sandbox.call(
                decode_file,
                data,
                suffix,
                loc,
                max_size,
                allowance,
                temp_root(),
                folder,
                loc=loc,
                what="decoding the image",
            )
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    b.charge(arr.nbytes, loc, "the decoded image")
    arr.flags.writeable = False
    b.keep_image(key, arr)
    return arr


def decode_file(
    data: bytes,
    suffix: str,
    loc: tuple[str | int, ...],
    max_size: int,
    allowance: int | None,
    tmp_root: str | None,
    folder: str | None = None,
) -> NDArray[np.uint8]:
    """OpenImageIO's decode of one image through a private temporary file (in `folder`, which
    the caller made and removes; else in a folder of its own); its size (side and bytes
    decoded, against `allowance`) is checked from the header before the pixels are read."""
    oiio = _oiio()
    tmp_ctx: Any
    if folder is not None:
        tmp_ctx = contextlib.nullcontext(folder)
    else:
        try:
            tmp_ctx = tempfile.TemporaryDirectory(prefix=_folder_prefix(), dir=tmp_root)
        except OSError as e:
            raise _storage(e, tmp_root) from None
    with tmp_ctx as tmp:
        path = Path(tmp) / f"in{suffix}"
        try:
            path.write_bytes(data)
        except OSError as e:
            raise _storage(e, tmp_root) from None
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
            need = spec.width * spec.height * max(spec.nchannels, 4)
            if allowance is not None and need > allowance:
                from renderer.budget import SETTING
                from renderer.errors import LimitError

                raise LimitError(
                    loc,
                    f"a {spec.width}x{spec.height} image decodes to {need:,} bytes, past what "
                    f"is left of this request's memory budget ({allowance:,} bytes; {SETTING})",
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


def _storage(e: OSError, root: str | None) -> OSError:
    import errno

    from renderer.errors import StorageFull

    if e.errno in (errno.ENOSPC, errno.EDQUOT):
        where = root or tempfile.gettempdir()
        return StorageFull(f"no room for a decoder's temporary file in {where} ({TMPDIR_ENV})")
    return e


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


def encode_apng(
    frames: list[NDArray[np.uint8]], frame_ms: int | list[int] = APNG_FRAME_MS
) -> bytes:
    """An animated PNG of RGBA frames, looping. Pillow writes it: OpenImageIO writes no APNG,
    and Pillow is the maintained Python imaging library whose PNG plug-in has written APNG
    (acTL, fcTL, fdAT) since 7.1; its output depends on its zlib alone (deterministic). Pillow
    stores a frame as the rectangle that changed from the one before, and merges identical
    consecutive frames (their times add up). `frame_ms` is one time for every frame, or each
    frame's. A viewer without APNG support shows the first frame. One frame is a plain PNG."""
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
