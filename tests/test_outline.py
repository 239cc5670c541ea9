"""outline: the inverted hull, a constant width in pixels at any distance, drawn only around the
silhouette; a scene without it has the key and the bytes it always had."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from renderer.gl import GLRenderer
from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from service.render import json_bytes, render_scene

RED = [255, 0, 0, 255]


def _sphere(distance: float, outline: dict[str, Any] | None, **extra: Any) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "mesh": {"builtin": "sphere", "detail": 4},
        "camera": {"eye": [0, 0, distance], "fov_y": 40.0},
        "image": {"width": 160, "height": 160, "background": [0, 0, 0, 255]},
        **extra,
    }
    if outline is not None:
        doc["outline"] = outline
    return doc


def _final(gl: GLRenderer, doc: dict[str, Any]) -> Any:
    return render_scene(to_render_scene(parse_scene(doc)), gl)


def _pixels(png: bytes) -> np.ndarray:
    from renderer.images import decode_image

    return decode_image(png, ("final",)).astype(int)


@pytest.mark.parametrize("distance", [4.0, 9.0])
@pytest.mark.parametrize("width", [2.0, 4.0])
def test_the_ring_is_as_wide_as_asked_at_any_distance(
    gl: GLRenderer, distance: float, width: float
) -> None:
    img = _pixels(_final(gl, _sphere(distance, {"color": RED, "width": width})).images["final"])
    red = (img == RED).all(axis=2)
    for row in (img.shape[0] // 2, img.shape[0] // 2 - 1):
        runs = np.flatnonzero(red[row])
        assert runs.size, "no outline on the centre row"
        # the ring's left and right crossings of the row through the centre
        left = runs[runs < img.shape[1] // 2]
        right = runs[runs >= img.shape[1] // 2]
        for side in (left, right):
            assert abs(side.size - width) <= 1.0, (distance, width, side)


def test_the_outline_only_covers_background_and_leaves_the_rest(gl: GLRenderer) -> None:
    doc = _sphere(4.0, None, outputs={"images": ["final", "color0"], "vertices": True})
    plain = _final(gl, doc)
    lined = _final(gl, {**doc, "outline": {"color": RED, "width": 3.0}})
    a, b = _pixels(plain.images["final"]), _pixels(lined.images["final"])
    changed = (a != b).any(axis=2)
    assert changed.any()
    assert (a[changed] == [0, 0, 0, 255]).all()  # only where the background was
    assert plain.images["color0"] == lined.images["color0"]
    assert json_bytes(plain.vertices) == json_bytes(lined.vertices)


def test_a_scene_without_an_outline_keeps_its_key(gl: GLRenderer) -> None:
    plain = _final(gl, _sphere(4.0, None))
    lined = _final(gl, _sphere(4.0, {"width": 2.0}))
    assert '"outline"' not in plain.shader_key and '"outline":true' in lined.shader_key
    again = _final(gl, _sphere(4.0, None))
    assert again.images["final"] == plain.images["final"]


def test_outline_and_antialiasing_together(gl: GLRenderer) -> None:
    doc = _sphere(
        4.0, {"color": RED, "width": 3.0}, image={"width": 96, "height": 96, "samples": 4}
    )
    img = _pixels(_final(gl, doc).images["final"])
    assert (img == RED).all(axis=2).sum() > 100
    partial_red = (img[..., 0] > 0) & (img[..., 0] < 255) & (img[..., 1] == 0)
    assert partial_red.any()  # the ring's outer edge blends into the background
