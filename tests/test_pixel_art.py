"""Sprite finishes (issue 24): the majority downscale on crafted images, binary alpha, a limited
palette and the silhouette outline, through real renders."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from renderer import finish
from renderer.gl.outline.silhouette import silhouette
from renderer.images import decode_image
from schemas.parse import SceneInvalid, parse_scene

A = [200, 10, 10, 255]
B = [10, 200, 10, 255]
C = [10, 10, 200, 128]


def test_each_block_keeps_its_majority_colour_never_a_blend() -> None:
    img = np.zeros((4, 6, 4), np.uint8)
    img[0:2, 0:2] = [A, A, A, B][0]  # a block of A, one pixel B
    img[1, 1] = B
    img[0:2, 2:4] = A  # tie: A A / B B -> A, met first in row-major order
    img[1, 2:4] = B
    img[0:2, 4:6] = C  # all C
    img[2:4, 0:2] = B  # tie B B / A A -> B
    img[3, 0:2] = A
    img[2:4, 2:4] = [[A, B], [C, C]]  # C twice, A and B once: C
    img[2:4, 4:6] = [[A, B], [B, C]]  # B twice
    out = finish.downscale_majority(img, 2)
    want = np.array([[A, A, C], [B, C, B]], np.uint8)
    np.testing.assert_array_equal(out, want)
    colours = {tuple(p) for p in img.reshape(-1, 4)}
    assert {tuple(p) for p in out.reshape(-1, 4)} <= colours  # nothing the render did not draw
    assert finish.downscale_majority(img, 1) is img


def test_silhouette_is_a_ring_outside_the_mask_exactly_width_thick() -> None:
    img = np.zeros((24, 24, 4), np.uint8)
    img[8:14, 6:17] = [90, 90, 90, 255]
    img[14:18, 10:13] = [90, 90, 90, 255]
    ink = (5, 6, 7, 255)
    for width in (1, 2, 3):
        out = silhouette(img, ink, width)
        mask = img[:, :, 3] > 0
        np.testing.assert_array_equal(out[mask], img[mask])  # no ink inside the figure
        ring = (out == ink).all(axis=2) & ~mask
        ys, xs = np.nonzero(mask)
        for y in range(24):
            for x in range(24):
                if mask[y, x]:
                    continue
                d = int(np.max(np.maximum(abs(ys - y), abs(xs - x)).min(keepdims=True)))
                assert ring[y, x] == (d <= width), (width, y, x, d)


def _doc(**extra: Any) -> dict[str, Any]:
    return {
        "mesh": {"builtin": "torus", "detail": 3},
        "image": {"width": 48, "height": 40, "background": [0, 0, 0, 0]},
        "lights": [{"kind": "directional", "direction": [-1.0, -1.0, -1.0]}],
        "channels": {"color1": {"lighting": True, "diffuse": "clamp", "attenuation": "none"}},
        "texgens": [{"source": "color1"}],
        "textures": [{"rows": [[[40, 30, 90, 255], [90, 130, 200, 255], [240, 240, 255, 255]]]}],
        "stages": [
            {
                "preset": "replace",
                "alpha": {"a": "zero", "b": "zero", "c": "zero", "d": "konst"},
                "konst": [0, 0, 0, 255],
            }
        ],
        "outputs": {"vertices": False},
        **extra,
    }


def _final(client: Any, doc: dict[str, Any]) -> np.ndarray:
    r = client.post("/v1/render", json=doc)
    assert r.status_code == 200, r.text
    return decode_image(r.content, ("final",))


def test_pixel_art_through_the_service(client: Any) -> None:
    art = _final(client, _doc(pixel_art={"downscale": 4, "alpha_threshold": 128, "palette": 3}))
    assert art.shape == (40, 48, 4)  # the size asked for, drawn 4x larger
    assert set(np.unique(art[:, :, 3])) <= {0, 255}  # binary alpha
    opaque = art[art[:, :, 3] == 255]
    assert len({tuple(p) for p in opaque}) <= 3
    assert (art[art[:, :, 3] == 0] == 0).all()  # cleared pixels hold no colour
    # the reduction of the 4x render by the majority rule: the same pixels
    big = _final(client, _doc(image={"width": 192, "height": 160, "background": [0, 0, 0, 0]}))
    reduced = finish.downscale_majority(big, 4)
    assert (reduced[:, :, 3] > 0).sum() == pytest.approx((art[:, :, 3] > 0).sum(), rel=0.05)


def test_the_silhouette_outline_rings_the_final_mask(client: Any) -> None:
    plain = _final(client, _doc(pixel_art={"downscale": 2}))
    lined = _final(
        client,
        _doc(
            pixel_art={"downscale": 2},
            outline={"method": "silhouette", "width": 1.0, "color": [20, 10, 30, 255]},
        ),
    )
    mask = plain[:, :, 3] > 0
    np.testing.assert_array_equal(lined[mask], plain[mask])  # no ink inside the figure
    np.testing.assert_array_equal(
        lined, silhouette(plain, (20, 10, 30, 255), 1)
    )  # exactly the 1 px ring outside the mask


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("pixel_art", {"downscale": 9}),
        ("pixel_art", {"downscale": 0}),
        ("pixel_art", {"palette": 1}),
        ("pixel_art", {"palette": 257}),
        ("pixel_art", {"alpha_threshold": 256}),
        ("outline", {"method": "silhouette", "crease_angle": 30.0}),
        ("outline", {"method": "silhouette", "width": 0.0}),
    ],
)
def test_finishes_at_their_extremes_are_refused_naming_the_field(
    client: Any, field: str, value: Any
) -> None:
    r = client.post("/v1/render", json=_doc(**{field: value}))
    assert r.status_code == 422, r.text
    assert r.json()["errors"][0]["loc"][0] == field
    with pytest.raises(SceneInvalid):
        parse_scene(_doc(**{field: value}))


def test_pixel_art_counts_against_the_pixel_limit(client: Any) -> None:
    doc = _doc(image={"width": 1024, "height": 1024}, pixel_art={"downscale": 8})
    r = client.post("/v1/render", json=doc)
    assert r.status_code == 413 and "pixel_art.downscale" in r.json()["detail"]


@pytest.fixture(scope="module")
def client() -> Any:
    from fastapi.testclient import TestClient

    from service.http.app import create_app
    from service.settings import Settings

    with TestClient(create_app(Settings(max_pixels=2048 * 2048)), base_url="http://localhost") as c:
        yield c
