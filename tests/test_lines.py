"""The lines outline (issue 36), measured on byte-built hard cases through the real EGL path:
closed around the figure on opaque and transparent backgrounds with and without anti-aliasing,
exactly `width` wide, and no ink where one part merely lies over another (the hull's blob)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from renderer.gl import GLRenderer
from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from service.render import render_scene
from tests.shapes import arrays as _arrays
from tests.shapes import box as _box
from tests.shapes import sphere as _sphere
from tests.test_outline import _pixels, _voxels

INK = [255, 0, 0, 255]
BACK = [0, 0, 255, 255]


BRIM = ([-0.9, 0.63, -0.5], [0.9, 0.7, 0.95])


def _brim() -> dict[str, Any]:
    """A head under a hat brim that juts out towards the viewer: seen from above, the brim lies
    over the head."""
    return _arrays(_sphere([0, 0, 0], 0.6), _box(*BRIM))


def _limb() -> dict[str, Any]:
    """A body and a thin limb held away from it against the background."""
    return _arrays(
        _box([-0.4, -0.6, -0.3], [0.4, 0.6, 0.3]), _box([0.55, -0.5, -0.04], [0.63, 0.7, 0.04])
    )


CASES = {"voxels": _voxels, "brim": _brim, "limb": _limb}
CAMERA = {"eye": [1.6, 1.2, 3.4], "target": [0.3, 0.3, 0.2], "fov_y": 45.0}


def _render(gl: GLRenderer, mesh: dict[str, Any], size: int, **extra: Any) -> np.ndarray:
    doc = {
        "mesh": mesh,
        "camera": CAMERA,
        "lights": [{"kind": "directional", "direction": [-0.3, -1, -0.5]}],
        "registers": {"material0": [200, 200, 200, 255], "ambient0": [60, 60, 60, 255]},
        "image": {"width": size, "height": size, "background": BACK},
        **extra,
    }
    return _pixels(render_scene(to_render_scene(parse_scene(doc)), gl).images["final"])


def _grow(mask: np.ndarray, radius: float) -> np.ndarray:
    """The pixels within `radius` (Euclidean, centre to centre) of the mask."""
    out = mask.copy()
    r = math.floor(radius)
    h, w = mask.shape
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if (dx or dy) and dx * dx + dy * dy <= radius * radius:
                shifted = np.zeros_like(mask)
                ys, yd = (
                    (slice(0, h - dy), slice(dy, h))
                    if dy >= 0
                    else (slice(-dy, h), slice(0, h + dy))
                )
                xs, xd = (
                    (slice(0, w - dx), slice(dx, w))
                    if dx >= 0
                    else (slice(-dx, w), slice(0, w + dx))
                )
                shifted[yd, xd] = mask[ys, xs]
                out |= shifted
    return out


def _boundary(mask: np.ndarray) -> np.ndarray:
    """The mask's pixels with a 4-neighbour outside it."""
    outside = ~mask
    edge = np.zeros_like(mask)
    edge[1:] |= outside[:-1]
    edge[:-1] |= outside[1:]
    edge[:, 1:] |= outside[:, :-1]
    edge[:, :-1] |= outside[:, 1:]
    return mask & edge


def _outer_ring(
    gl: GLRenderer,
    mesh: dict[str, Any],
    size: int,
    width: float,
    transparent: bool,
    samples: int = 1,
    **extra: Any,
) -> tuple[np.ndarray, np.ndarray]:
    """The figure (drawn without outline or anti-aliasing) and the ink of its outer lines
    (inner: false, so that every ink pixel is the silhouette's), drawn on a transparent or the
    opaque blue background with `samples`."""
    body = ~(_render(gl, mesh, size, **extra)[..., :3] == BACK[:3]).all(axis=2)
    background = [0, 0, 0, 0] if transparent else BACK
    img = _render(
        gl,
        mesh,
        size,
        **{
            **extra,
            "image": {"width": size, "height": size, "background": background, "samples": samples},
            "outline": {"method": "lines", "width": width, "color": INK, "inner": False},
        },
    )
    return body, (img[..., :3] == INK[:3]).all(axis=2) & (img[..., 3] == 255)


def _assert_ring(body: np.ndarray, ink: np.ndarray, width: float, gaps: float = 0.0) -> np.ndarray:
    """Every pixel outside the figure within width - 1 of it is ink (closed, and at least that
    wide) but for a share `gaps` of them, and no ink lies past width + 1 (at most that wide).
    Returns the pixels that must be ink."""
    must = _grow(body, width - 1.0) & ~body
    missed = must & ~ink
    assert missed.sum() <= gaps * must.sum(), f"{missed.sum()} gaps"
    stray = ink & ~_grow(body, width + 1.0)
    assert stray.sum() == 0, f"{stray.sum()} ink pixels past width + 1"
    return must


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("size", [64, 128, 512])
@pytest.mark.parametrize("samples", [1, 4])
@pytest.mark.parametrize("transparent", [False, True])
def test_the_line_is_closed_and_exactly_as_wide_as_asked(
    gl: GLRenderer, case: str, size: int, samples: int, transparent: bool
) -> None:
    """Outer lines only (inner: false), so that every ink pixel is the silhouette's: every
    pixel outside the figure within width - 1 of it is ink (closed, and at least that wide),
    and no ink pixel lies farther than width + 1 from it (at most that wide)."""
    width = 3.0 if size > 64 else 2.0
    body, ink = _outer_ring(gl, CASES[case](), size, width, transparent, samples)
    assert body.sum() > 100 and ink.sum() > 0
    # an anti-aliased body edge may win a pixel the line would take (its centre uncovered)
    _assert_ring(body, ink, width, 0.0 if samples == 1 else 0.02)
    assert not (ink & _grow(body, 0) & ~_boundary(body)).any() or samples > 1


def test_no_ink_where_a_part_merely_lies_over_another(gl: GLRenderer) -> None:
    """The brim over the head: the lines method inks the brim's contour on the head, `width`
    wide, and nothing else of the head (creases off, to see the contours alone): every ink
    pixel lies within width + 1 of the figure's or the brim's outline, and the brim's outline
    over the head is inked along its whole length."""
    mesh = _brim()
    size = 256
    body = ~(_render(gl, mesh, size)[..., :3] == BACK[:3]).all(axis=2)
    brim = ~(_render(gl, _arrays(_box(*BRIM)), size)[..., :3] == BACK[:3]).all(axis=2)
    head_only = body & ~brim
    outline = {"method": "lines", "width": 3.0, "color": INK, "crease_angle": 179.0}
    img = _render(gl, mesh, size, outline=outline)
    ink = (img[..., :3] == INK[:3]).all(axis=2)
    contours = _boundary(body) | _boundary(brim)
    stray = ink & ~_grow(contours, 4.0)
    assert stray.sum() == 0, f"{stray.sum()} ink pixels away from every contour"
    over = _boundary(brim) & _grow(head_only, 1.0)  # the brim's outline where the head is
    assert over.sum() > 50
    assert (_grow(ink, 1.5) & over).sum() >= 0.95 * over.sum()
    assert (ink & head_only).sum() <= 3.5 * over.sum()  # a line along it, not a blob


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("transparent", [False, True])
def test_the_line_holds_at_the_pixel_arts_downscale(
    gl: GLRenderer, case: str, transparent: bool
) -> None:
    """Drawn twice as large and reduced by the majority rule (pixel_art.downscale 2), the line
    is still closed and `width` answer pixels wide."""
    art = {"pixel_art": {"downscale": 2, "alpha_threshold": 1}}
    body, ink = _outer_ring(gl, CASES[case](), 96, 2.0, transparent, **art)
    assert _assert_ring(body, ink, 2.0).sum() > 0


@pytest.mark.parametrize("model", ["RobotExpressive.glb", "Duck.glb", "CesiumMilkTruck.glb"])
@pytest.mark.parametrize("samples", [1, 4])
@pytest.mark.parametrize("transparent", [False, True])
def test_the_line_is_closed_on_the_shared_models(
    gl: GLRenderer, assets: Any, model: str, samples: int, transparent: bool
) -> None:
    """The shared real models (a rigged robot, the Duck, the Milk Truck with its hard edges):
    the outer line closed and at most width + 1 wide, on either background, with and without
    anti-aliasing."""
    import base64

    mesh = {"glb": base64.b64encode((assets / model).read_bytes()).decode()}
    view = {"camera": {"view": "three_quarter"}}  # each framed as a viewer frames it
    body, ink = _outer_ring(gl, mesh, 128, 2.0, transparent, samples, **view)
    must = _assert_ring(body, ink, 2.0, 0.0 if samples == 1 else 0.02)
    assert must.sum() > 100


def test_width_by_depth_thins_the_farther_line(gl: GLRenderer) -> None:
    """Two equal spheres, one three times as far: with width_by_depth the farther one's ring
    is about a third as wide (at least 1 px), the nearer one's as wide as asked; without it
    both rings are the width. Other methods refuse the option."""
    mesh = _arrays(_sphere([-0.9, 0.0, 0.0], 0.5), _sphere([1.2, 0.0, -6.0], 1.5))
    camera = {"eye": [0.0, 0.0, 3.0], "target": [0.0, 0.0, 0.0], "fov_y": 60.0}

    def rings(by_depth: bool) -> tuple[float, float]:
        line = {"method": "lines", "width": 6.0, "color": INK, "inner": False}
        img = _render(gl, mesh, 256, camera=camera, outline={**line, "width_by_depth": by_depth})
        ink = (img[..., :3] == INK[:3]).all(axis=2)
        left, right = ink[:, :110], ink[:, 140:]
        body = ~(_render(gl, mesh, 256, camera=camera)[..., :3] == BACK[:3]).all(axis=2)
        # a ring's width: its ink over its figure's perimeter
        return (
            left.sum() / _boundary(body[:, :110]).sum(),
            right.sum() / _boundary(body[:, 140:]).sum(),
        )

    near, far = rings(False)
    assert abs(near - far) < 1.0 and near > 5.0, (near, far)
    near, far = rings(True)
    assert near > 5.0 and 1.0 <= far < 3.0, (near, far)
    r = parse_or_error({"mesh": {"builtin": "sphere"}, "outline": {"width_by_depth": True}})
    assert r == ["outline", "width_by_depth"]


def parse_or_error(doc: dict[str, Any]) -> list[Any] | None:
    from schemas.parse import SceneInvalid

    try:
        parse_scene(doc)
    except SceneInvalid as e:
        return list(e.errors[0]["loc"])
    return None


def test_material_ink_takes_the_outlined_surfaces_colour_darkened(gl: GLRenderer) -> None:
    """outline.color material (lines): every pixel of the ring around a flat-coloured sphere in
    the cel look is that colour (lit or shadow band) times 0.45, none the default black; the
    ring is closed as the coloured ink's is. Other methods refuse it naming the field."""
    from renderer.gl.outline.lines import MATERIAL_INK

    mesh = {"builtin": "sphere", "detail": 4}

    def render(**extra: Any) -> np.ndarray:
        doc = {
            "mesh": mesh,
            "camera": CAMERA,
            "image": {"width": 128, "height": 128, "background": BACK},
            "look": {"kind": "cel", "color": [200, 80, 80, 255]},
            **extra,
        }
        return _pixels(render_scene(to_render_scene(parse_scene(doc)), gl).images["final"])

    plain = render()
    body = ~(plain[..., :3] == BACK[:3]).all(axis=2)
    outline = {"method": "lines", "width": 3.0, "color": "material", "inner": False}
    img = render(outline=outline)
    ring = _grow(body, 2.0) & ~body
    assert ring.sum() > 100
    bands = {tuple(c) for c in plain[body][:, :3].tolist()}
    darkened = {tuple(int(v * MATERIAL_INK + 0.5) for v in c) for c in bands}
    seen = {tuple(c) for c in img[ring][:, :3].tolist()}
    assert seen <= darkened, seen - darkened
    assert (0, 0, 0) not in seen
    assert parse_or_error({"mesh": mesh, "outline": {"color": "material"}}) == ["outline", "color"]
