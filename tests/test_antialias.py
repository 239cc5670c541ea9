"""image.samples: the final image multisampled and resolved. Shading stays one exact value a
pixel, so the dump, the texels, the debug images and every interior pixel are those of
samples 1; only coverage at edges blends."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from renderer.gl import GLRenderer
from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from service.render import json_bytes, render_scene

KNOT: dict[str, Any] = {
    "mesh": {"builtin": "knot", "detail": 3},
    "texgens": [{"source": "color0"}],
    "textures": [{"rows": [[[40, 30, 80, 255], [200, 90, 120, 255], [255, 230, 190, 255]]]}],
    "stages": [{"preset": "replace"}],
    "image": {"width": 128, "height": 128},
    "outputs": {"images": ["final", "color0", "texel0"], "vertices": True},
}


def _render(gl: GLRenderer, doc: dict[str, Any], samples: int) -> Any:
    doc = {**doc, "image": {**doc["image"], "samples": samples}}
    return render_scene(to_render_scene(parse_scene(doc)), gl)


def _pixels(png: bytes) -> np.ndarray:
    from renderer.images import decode_image

    return decode_image(png, ("final",)).astype(int)


@pytest.mark.parametrize("accuracy", ["hardware", "reference"])
def test_the_dump_and_debug_images_are_those_of_samples_1(gl: GLRenderer, accuracy: str) -> None:
    doc = {**KNOT, "accuracy": accuracy}
    one, four = _render(gl, doc, 1), _render(gl, doc, 4)
    assert json_bytes(one.vertices) == json_bytes(four.vertices)
    for name in ("color0", "texel0"):
        assert one.images[name] == four.images[name], name
    assert one.images["final"] != four.images["final"]
    assert one.shader_key == four.shader_key  # the same program: samples is no key field


def test_interior_pixels_are_unchanged_and_edges_blend(gl: GLRenderer) -> None:
    one = _pixels(_render(gl, KNOT, 1).images["final"])
    four = _pixels(_render(gl, KNOT, 4).images["final"])
    # interior: a pixel whose 3x3 neighbourhood is one colour at samples 1
    pad = np.pad(one, ((1, 1), (1, 1), (0, 0)), mode="edge")
    same = np.ones(one.shape[:2], dtype=bool)
    for dy in range(3):
        for dx in range(3):
            same &= (pad[dy : dy + 128, dx : dx + 128] == one).all(axis=2)
    assert same.sum() > 128 * 128 // 2
    assert (four[same] == one[same]).all()
    # edges: partly covered pixels take alpha between the background's and the knot's
    partial = (four[..., 3] > 0) & (four[..., 3] < 255)
    assert partial.sum() > 100
    assert not ((one[..., 3] > 0) & (one[..., 3] < 255)).any()


def test_an_edge_pixel_is_the_blend_of_its_covered_samples(gl: GLRenderer) -> None:
    # a white quad whose right edge runs down the middle of pixel column 8 (of 16)
    x = -1 + 8.5 / 8
    doc = {
        "mesh": {
            "arrays": {
                "positions": [[-1.5, -1.5, 0], [x, -1.5, 0], [x, 1.5, 0], [-1.5, 1.5, 0]],
                "normals": [[0, 0, 1]] * 4,
                "indices": [0, 1, 2, 0, 2, 3],
            }
        },
        "camera": {"eye": [0, 0, 1], "projection": "orthographic", "ortho_height": 2.0},
        "image": {"width": 16, "height": 16},
        "channels": {"color0": {"lighting": False}},
        "outputs": {"images": ["final"], "vertices": False},
    }
    img = _pixels(_render(gl, doc, 4).images["final"])
    assert (img[:, :8] == 255).all() and (img[:, 9:] == 0).all()
    # half the column's area, and 2 of the 4 standard sample positions: 255 / 2
    assert np.abs(img[:, 8] - 127.5).max() <= 1.0
    again = _pixels(_render(gl, doc, 4).images["final"])
    assert (again == img).all()  # deterministic


def test_samples_beyond_the_driver_are_clamped_and_deterministic(gl: GLRenderer) -> None:
    eight = _render(gl, KNOT, 8).images["final"]
    assert eight == _render(gl, KNOT, 8).images["final"]
    if gl.ctx.max_samples < 8:
        assert eight == _render(gl, KNOT, gl.ctx.max_samples).images["final"]


def test_reference_pixel_rate_says_it_does_not_apply_samples() -> None:
    doc = {**KNOT, "accuracy": "reference", "lighting_rate": "pixel"}
    doc["image"] = {**doc["image"], "samples": 4}
    scene = to_render_scene(parse_scene(doc))
    assert any("image.samples" in w for w in scene.warnings)
