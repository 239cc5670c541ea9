"""Golden images in reference accuracy (tests/golden.py states the tolerance)."""

from __future__ import annotations

import pytest

from renderer.gl import GLRenderer
from tests.golden import compare, golden_scenes, render

SCENES = golden_scenes()


def test_at_least_six_goldens() -> None:
    assert len(SCENES) >= 6


@pytest.mark.parametrize("name", sorted(SCENES))
def test_golden(gl: GLRenderer, name: str) -> None:
    ok, why = compare(name, render(SCENES[name], gl))
    assert ok, why


def test_a_failure_writes_actual_expected_and_diff(gl: GLRenderer) -> None:
    from tests.golden import ARTIFACTS

    img = render(SCENES["ramp_row_by_register"], gl).copy()
    img[: img.shape[0] // 2] = 255 - img[: img.shape[0] // 2]  # spoil half the image
    ok, why = compare("ramp_row_by_register", img)
    assert not ok and "differ" in why
    for kind in ("actual", "expected", "diff"):
        assert (ARTIFACTS / f"ramp_row_by_register.{kind}.png").exists()
