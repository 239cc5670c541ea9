"""Combine stages on given inputs (semantics.md section 8)."""

from __future__ import annotations

import numpy as np
import pytest

from renderer.gx.combine import combine
from schemas.boundary import _stage
from schemas.scene import Stage as DocStage


def stage(**kw):  # type: ignore[no-untyped-def]
    return _stage(DocStage(**kw))


RAS = np.array([[0.5, 1.0, 0.0, 0.25]])
TEX = np.array([[0.2, 0.4, 0.6, 0.8]])
PAIRS = (RAS, np.array([[1.0, 0.0, 1.0, 1.0]]))


@pytest.mark.parametrize(
    ("preset", "expected"),
    [
        ("modulate", [0.1, 0.4, 0.0, 0.2]),
        ("replace", [0.2, 0.4, 0.6, 0.8]),
        ("passclr", [0.5, 1.0, 0.0, 0.25]),
        # decal: lerp(raster, texture, texture alpha 0.8); alpha from the raster
        ("decal", [0.5 * 0.2 + 0.2 * 0.8, 1.0 * 0.2 + 0.4 * 0.8, 0.6 * 0.8, 0.25]),
        # blend: raster * (1 - texture) + texture; alpha modulated
        ("blend", [0.5 * 0.8 + 0.2, 1.0 * 0.6 + 0.4, 0.6, 0.25 * 0.8]),
    ],
)
def test_presets_in_fast(preset: str, expected: list[float]) -> None:
    out = combine([stage(preset=preset)], PAIRS, [TEX], hardware=False)
    np.testing.assert_allclose(out[0], expected, atol=1e-12)


def test_hardware_rounds_every_stage_to_8_bits() -> None:
    # modulate 0.5 x 0.5 = 0.25 -> 63.75 -> 64/255; a second stage multiplies the rounded value
    tex = np.array([[0.5, 0.5, 0.5, 0.5]])
    ras = np.array([[0.5, 0.5, 0.5, 0.5]])
    s = stage(preset="modulate")
    s2 = stage(
        preset="passclr",
        color={"a": "zero", "b": "prev", "c": "texture", "d": "zero"},
        alpha={"a": "zero", "b": "prev", "c": "texture", "d": "zero"},
    )
    hw = combine([s, s2], (ras, ras), [tex, tex], hardware=True)
    first = 64 / 255
    np.testing.assert_allclose(hw[0, 0], np.floor(first * 0.5 * 255 + 0.5) / 255)
    fast = combine([s, s2], (ras, ras), [tex, tex], hardware=False)
    np.testing.assert_allclose(fast[0, 0], 0.125)


def test_bias_scale_and_clamp() -> None:
    s = stage(
        preset="passclr",
        color={"d": "raster", "bias": 0.5, "scale": 2.0},
        alpha={"d": "raster", "bias": -0.5},
    )
    out = combine([s], PAIRS, [None], hardware=False)
    np.testing.assert_allclose(out[0], [1.0, 1.0, 1.0, 0.0])  # clamped to [0, 1]


def test_alpha_inputs_broadcast_into_the_colour_op() -> None:
    # specular in ALPHA0 added onto the colour: d = prev, a*(1-c) + c*b with c = raster alpha
    s1 = stage(preset="replace")
    s2 = stage(
        preset="passclr",
        konst=[255, 255, 255, 255],
        color={"a": "prev", "b": "konst", "c": "raster_alpha", "d": "zero"},
        alpha={"d": "one"},
    )
    out = combine([s1, s2], PAIRS, [TEX, None], hardware=False)
    np.testing.assert_allclose(
        out[0], [0.2 * 0.75 + 0.25, 0.4 * 0.75 + 0.25, 0.6 * 0.75 + 0.25, 1.0]
    )


def test_konst_half_one_and_pair1() -> None:
    s = stage(
        preset="passclr",
        raster="pair1",
        konst=[0, 51, 255, 255],
        color={"a": "konst", "b": "raster", "c": "half", "d": "zero"},
        alpha={"d": "one"},
    )
    out = combine([s], PAIRS, [None], hardware=False)
    np.testing.assert_allclose(out[0], [0.5, 0.1, 1.0, 1.0])
