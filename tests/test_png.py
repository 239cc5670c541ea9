"""The PNG writer (renderer/png.py): every image kind round-trips exactly through OpenImageIO
and Pillow, in both modes, with the same bytes every time; the setting is checked at start."""

from __future__ import annotations

import io
import zlib

import numpy as np
import pytest
from pydantic import ValidationError

from renderer import png
from renderer.images import decode_image, encode_png, png_mode, set_png_mode
from service.settings import Settings

SHAPES = [(1, 1, 4), (1, 4096, 4), (4096, 1, 4), (7, 13, 4), (31, 33, 4), (5, 3, 1), (4, 6, 3)]


def _pillow(data: bytes) -> np.ndarray:
    from PIL import Image

    arr = np.asarray(Image.open(io.BytesIO(data)))
    return arr[..., None] if arr.ndim == 2 else arr


def _images() -> list[np.ndarray]:
    rng = np.random.default_rng(15)
    images = [rng.integers(0, 256, s, dtype=np.uint8) for s in SHAPES]
    # an alpha debug image: grey in RGB, opaque; and a toon-like image of a few flat bands
    grey = np.repeat(rng.integers(0, 256, (9, 11, 1), dtype=np.uint8), 3, axis=2)
    images.append(np.concatenate([grey, np.full((9, 11, 1), 255, np.uint8)], axis=2))
    bands = np.zeros((64, 80, 4), np.uint8)
    bands[:, :, 3] = 255
    bands[:, 20:40, :3] = [200, 90, 120]
    bands[:, 40:, :3] = [255, 230, 190]
    images.append(bands)
    return images


@pytest.mark.parametrize("mode", png.PNG_MODES)
def test_every_kind_round_trips_through_oiio_and_pillow(mode: png.PngMode) -> None:
    for img in _images():
        data = png.encode(img, mode)
        assert data[:8] == png.SIGNATURE
        assert (_pillow(data) == img).all(), img.shape
        decoded = decode_image(data, ("x",))  # RGBA: grey and RGB gain opaque alpha
        if img.shape[2] == 4:
            assert (decoded == img).all(), img.shape
        else:
            assert (decoded[..., :3] == img).all() and (decoded[..., 3] == 255).all(), img.shape
        assert png.encode(img, mode) == data  # deterministic


def test_a_bottom_up_view_encodes_as_its_packed_copy() -> None:
    img = np.random.default_rng(2).integers(0, 256, (20, 9, 4), dtype=np.uint8)
    view = img[::-1]  # how the GL readback hands its rows over
    assert png.encode(view) == png.encode(np.ascontiguousarray(view))
    assert (_pillow(png.encode(view)) == view).all()


def test_the_modes_trade_time_for_bytes_on_a_toon_image() -> None:
    bands = _images()[-1]
    fast, small = png.encode(bands, "fast"), png.encode(bands, "small")
    assert fast != small and len(small) <= len(fast)
    assert (_pillow(fast) == _pillow(small)).all()


def test_chunks_carry_their_crc() -> None:
    data = png.encode(_images()[3])
    pos = 8
    kinds = []
    while pos < len(data):
        n = int.from_bytes(data[pos : pos + 4], "big")
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + n]
        crc = int.from_bytes(data[pos + 8 + n : pos + 12 + n], "big")
        assert crc == zlib.crc32(kind + body), kind
        kinds.append(kind)
        pos += 12 + n
    assert kinds == [b"IHDR", b"IDAT", b"IEND"]


def test_bad_pixels_are_refused() -> None:
    for bad in (np.zeros((0, 4, 4), np.uint8), np.zeros((2, 2, 5), np.uint8), np.zeros((2, 2))):
        with pytest.raises(ValueError):
            png.encode(bad)  # type: ignore[arg-type]


def test_the_setting_is_checked_at_start_and_chooses_the_mode() -> None:
    with pytest.raises(ValidationError, match="png"):
        Settings(png="medium")  # type: ignore[arg-type]
    assert Settings.from_env({"TOONLIT_PNG": "small"}).png == "small"
    before = png_mode()
    img = _images()[-1]
    try:
        set_png_mode("small")
        assert encode_png(img) == png.encode(img, "small")
        set_png_mode("fast")
        assert encode_png(img) == png.encode(img, "fast")
        with pytest.raises(ValueError, match="TOONLIT_PNG"):
            set_png_mode("medium")
    finally:
        set_png_mode(before)


@pytest.mark.parametrize("mode", png.PNG_MODES)
def test_images_of_many_bands_join_into_one_stream(
    mode: png.PngMode, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Bands deflated apart (in parallel) make one zlib stream with the whole image's
    Adler-32; the split depends on the shape alone, so the bytes do not depend on the cores."""
    img = np.random.default_rng(7).integers(0, 256, (37, 29, 4), dtype=np.uint8)
    img[10:20] = 90  # some flat rows, as a toon image has
    monkeypatch.setattr(png, "BAND_BYTES", 300)  # 3 rows a band: 13 bands, the last short
    banded = png.encode(img, mode)
    assert (_pillow(banded) == img).all() and (decode_image(banded, ("x",)) == img).all()
    monkeypatch.setattr(png.workpool, "WORKERS", 1)
    assert png.encode(img, mode) == banded  # one helper or many: the same bytes
    monkeypatch.setattr(png, "BAND_BYTES", 1 << 30)
    whole = png.encode(img, mode)
    assert (_pillow(whole) == img).all() and whole != banded
    idat = banded[33 + 8 : -12 - 4]  # IDAT's body: after the signature and IHDR, before IEND
    scan = np.concatenate([np.zeros((37, 1), np.uint8), img.reshape(37, -1)], axis=1)
    assert zlib.decompress(idat) == scan.tobytes()


def test_a_share_inside_a_shared_item_cannot_deadlock_the_pool() -> None:
    """Several large PNGs encoded at once, each deflated in bands: the inner shares ran on
    the pool's own threads and waited for helpers queued behind themselves."""
    import threading

    from renderer import workpool

    results: list[list[list[int]]] = []

    def outer() -> None:
        items = list(range(2 * workpool.WORKERS + 3))
        results.append(workpool.share(lambda x: workpool.share(lambda y: x * y, [1, 2, 3]), items))

    t = threading.Thread(target=outer, daemon=True)
    t.start()
    t.join(20)
    assert not t.is_alive(), "nested shares deadlocked the pool"
    assert results[0] == [[x, 2 * x, 3 * x] for x in range(2 * workpool.WORKERS + 3)]
