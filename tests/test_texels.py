"""Texel selection: the seed's tables [0062]/[0063], its row-storage rule [0064], the gl rule."""

from __future__ import annotations

import numpy as np
import pytest

from renderer.gx.sampling import linear_indices, nearest_index, sample, selected_texel, wrap
from renderer.scene import Texture

W = 256

# seed [0062]: colour value -> nearest texel, W = 256, GX_NEAR
SEED_NEAREST = {0: 0, 64: 64, 127: 127, 128: 129, 192: 193, 254: 255, 255: 255}
# seed [0063]: colour value -> converted coordinate and the two texels consulted, GX_LINEAR
SEED_LINEAR = {
    0: (-0.5, (0, 0)),
    1: (0.504, (0, 1)),
    2: (1.508, (1, 2)),
    3: (2.512, (2, 3)),
    4: (3.516, (3, 4)),
    126: (125.994, (125, 126)),
    127: (126.998, (126, 127)),
    128: (128.002, (128, 129)),
    253: (253.492, (253, 254)),
    254: (254.496, (254, 255)),
    255: (255.5, (255, 255)),
}


@pytest.mark.parametrize(("c", "texel"), sorted(SEED_NEAREST.items()))
def test_seed_nearest_table(c: int, texel: int) -> None:
    u = np.array([c / 255.0 * W])
    assert int(wrap(nearest_index(u, "seed"), W, "clamp")[0]) == texel


def test_seed_nearest_skips_128_and_merges_254_255() -> None:
    c = np.arange(256)
    texels = wrap(nearest_index(c / 255.0 * W, "seed"), W, "clamp")
    assert 128 not in texels.tolist()
    assert texels[254] == texels[255] == 255


@pytest.mark.parametrize(("c", "expected"), sorted(SEED_LINEAR.items()))
def test_seed_linear_table(c: int, expected: tuple[float, tuple[int, int]]) -> None:
    coord, pair = expected
    u = np.array([c / 255.0 * W])
    i0, i1, f = linear_indices(u)
    # the seed prints the converted coordinate u - 0.5 to three decimals
    assert round(float(i0[0] + f[0]), 3) == pytest.approx(coord, abs=1e-3)
    assert (int(wrap(i0, W, "clamp")[0]), int(wrap(i1, W, "clamp")[0])) == pair


def _texel_pairs_for_row_id(n: int, height: int = 256) -> set[int]:
    g = 2 * n  # seed [0064]: table n is selected by colour value n*2
    v = np.array([g / 255.0 * height])
    i0, i1, _ = linear_indices(v)
    return {int(wrap(i0, height, "clamp")[0]), int(wrap(i1, height, "clamp")[0])}


def test_seed_row_storage_rule() -> None:
    # seed [0064]: table 0 at row 0 only; 1..63 at 2n-1 and 2n; 64..127 at 2n and 2n+1.
    assert _texel_pairs_for_row_id(0) == {0}
    for n in range(1, 64):
        assert _texel_pairs_for_row_id(n) == {2 * n - 1, 2 * n}, n
    for n in range(64, 128):
        assert _texel_pairs_for_row_id(n) == {2 * n, 2 * n + 1}, n
    touched = set().union(*(_texel_pairs_for_row_id(n) for n in range(128)))
    assert 127 not in touched  # "coordinate 127 may stay empty"
    # nearest sampling of each table lands inside the rows it is stored in
    for n in range(128):
        row = int(wrap(nearest_index(np.array([2 * n / 255.0 * 256]), "seed"), 256, "clamp")[0])
        assert row in _texel_pairs_for_row_id(n)


@pytest.mark.parametrize("w", [4, 8, 16, 100, 128, 256, 512])
def test_gl_rule_is_floor_c_w_over_255(w: int) -> None:
    c = np.arange(256)
    got = wrap(nearest_index(c / 255.0 * w, "gl"), w, "clamp")
    expected = np.minimum(np.floor(c * w / 255), w - 1)
    assert got.tolist() == expected.astype(int).tolist()


def test_colour_255_under_clamp_repeat_mirror() -> None:
    # c = 255 lands on u = W exactly: clamp reads W-1, repeat wraps to texel 0, mirror W-1
    # (research/gx_semantics.md section 6.3; hard case 14).
    u = np.array([1.0 * 8])
    for rule in ("seed", "gl"):
        i = nearest_index(u, rule)
        assert int(wrap(i, 8, "clamp")[0]) == 7
        assert int(wrap(i, 8, "repeat")[0]) == 0
        assert int(wrap(i, 8, "mirror")[0]) == 7


def _ramp(
    width: int, filt: str = "nearest", wrap_mode: str = "clamp", rule: str = "seed"
) -> Texture:
    texels = np.zeros((1, width, 4), dtype=np.uint8)
    texels[0, :, 0] = np.arange(width) * (255 // max(width - 1, 1))
    texels[0, :, 3] = 255
    return Texture(texels, filt, wrap_mode, rule)  # type: ignore[arg-type]


def test_sample_linear_rounds_to_8_bits_in_hardware() -> None:
    tex = Texture(
        np.array([[[0, 0, 0, 0], [255, 255, 255, 255]]], dtype=np.uint8), "linear", "clamp", "seed"
    )
    st = np.array([[0.5, 0.5], [0.625, 0.5]])  # u = 1.0 -> f = 0.5; u = 1.25 -> f = 0.75
    hw = sample(tex, st, fast=False)
    fast = sample(tex, st, fast=True)
    assert hw[:, 0].tolist() == [128.0, 191.0]  # 127.5 and 191.25, rounded half up
    assert fast[:, 0].tolist() == [127.5, 191.25]


def test_selected_texel_for_linear_is_first_of_pair() -> None:
    tex = _ramp(256, "linear")
    st = np.array([[128 / 255.0, 0.5]])
    assert selected_texel(tex, st, fast=False)[0].tolist() == [128, 0]


def test_fast_accuracy_uses_gl_rule() -> None:
    tex = _ramp(256)
    st = np.array([[128 / 255.0, 0.0]])
    assert selected_texel(tex, st, fast=False)[0, 0] == 129  # seed
    assert selected_texel(tex, st, fast=True)[0, 0] == 128  # GL sampler: floor(u)
