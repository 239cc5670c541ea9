"""outline: the inverted hull and the screen-space method, a constant width in pixels at any
distance, around the silhouette and, with a crease angle, along creases and material boundaries;
a scene without it has the key and the bytes it always had."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from renderer.gl import GLRenderer
from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from service.render import json_bytes, render_scene
from tests.gltf_builder import Builder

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


METHODS = ["hull", "screen", "lines"]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("distance", [4.0, 9.0])
@pytest.mark.parametrize("width", [2.0, 4.0])
def test_the_ring_is_as_wide_as_asked_at_any_distance(
    gl: GLRenderer, distance: float, width: float, method: str
) -> None:
    outline = {"color": RED, "width": width, "method": method}
    img = _pixels(_final(gl, _sphere(distance, outline)).images["final"])
    red = (img == RED).all(axis=2)
    for row in (img.shape[0] // 2, img.shape[0] // 2 - 1):
        runs = np.flatnonzero(red[row])
        assert runs.size, "no outline on the centre row"
        # the ring's left and right crossings of the row through the centre
        left = runs[runs < img.shape[1] // 2]
        right = runs[runs >= img.shape[1] // 2]
        for side in (left, right):
            assert abs(side.size - width) <= 1.0, (distance, width, side)


@pytest.mark.parametrize("method", METHODS)
def test_the_outline_only_covers_background_and_leaves_the_rest(
    gl: GLRenderer, method: str
) -> None:
    doc = _sphere(4.0, None, outputs={"images": ["final", "color0"], "vertices": True})
    plain = _final(gl, doc)
    lined = _final(gl, {**doc, "outline": {"color": RED, "width": 3.0, "method": method}})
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


# ------------------------------------------------------------------------------------ creases

CUBE_SIZE = 160


def _cube(gl: GLRenderer, eye: list[float], outline: dict[str, Any]) -> tuple[np.ndarray, Any]:
    doc = {
        "mesh": {"builtin": "cube"},
        "camera": {"eye": eye, "fov_y": 40.0},
        "image": {"width": CUBE_SIZE, "height": CUBE_SIZE, "background": [0, 0, 0, 255]},
        "outline": {"color": RED, "width": 2.0, **outline},
    }
    scene = to_render_scene(parse_scene(doc))
    return _pixels(render_scene(scene, gl).images["final"]), scene


def _to_pixel(scene: Any, p: np.ndarray) -> tuple[int, int]:
    clip = scene.camera.projection @ scene.camera.view @ np.append(p, 1.0)
    ndc = clip[:3] / clip[3]
    x = (ndc[0] + 1) / 2 * CUBE_SIZE
    y = (1 - ndc[1]) / 2 * CUBE_SIZE
    return int(y), int(x)


def _inked_near(red: np.ndarray, at: tuple[int, int], radius: int) -> bool:
    r, c = at
    return bool(red[max(r - radius, 0) : r + radius + 1, max(c - radius, 0) : c + radius + 1].any())


# the unit cube's 6 faces (outward normal) and 12 edges, each with the two faces it joins
FACES = [
    np.array(v, float)
    for v in ([1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1])
]


def _silhouette_only(method: str) -> dict[str, Any]:
    """The outline options that draw the silhouette alone: no crease angle, and for the lines
    method (whose inner lines are on by default) inner: false."""
    return {"inner": False} if method == "lines" else {}


def _edges() -> list[tuple[np.ndarray, np.ndarray, int, int]]:
    out = []
    for i, fi in enumerate(FACES):
        for j, fj in enumerate(FACES):
            if j <= i or abs(fi @ fj) > 0.5:
                continue
            along = np.cross(fi, fj)
            mid = 0.5 * (fi + fj)
            out.append((mid - 0.5 * along, mid + 0.5 * along, i, j))
    return out


@pytest.mark.parametrize("method", METHODS)
def test_creases_draw_the_cubes_12_edges_and_nothing_across_its_faces(
    gl: GLRenderer, method: str
) -> None:
    edges = _edges()
    assert len(edges) == 12
    seen: set[int] = set()
    for eye in ([3.0, 2.5, 4.0], [-3.0, -2.5, -4.0]):
        img, scene = _cube(gl, eye, {"method": method, "crease_angle": 60.0})
        # the lines method draws creases unless told not to (inner: false)
        plain, _ = _cube(gl, eye, {"method": method, **_silhouette_only(method)})
        red, plain_red = (img == RED).all(axis=2), (plain == RED).all(axis=2)
        facing = [f @ (np.array(eye) - 0.5 * f) > 0 for f in FACES]
        for k, (a, b, i, j) in enumerate(edges):
            if not (facing[i] or facing[j]):
                continue  # behind the cube from this side: hidden
            seen.add(k)
            crease = facing[i] and facing[j]
            for t in (0.25, 0.5, 0.75):
                at = _to_pixel(scene, a + t * (b - a))
                assert _inked_near(red, at, 1), (eye, k, t)
                if crease:  # without a crease angle, only the silhouette is drawn
                    assert not _inked_near(plain_red, at, 2), (eye, k, t)
        for f, face in enumerate(FACES):
            if facing[f]:
                centre = _to_pixel(scene, 0.5 * face)
                assert not _inked_near(red, centre, 6), (eye, f)
    assert seen == set(range(12))


@pytest.mark.parametrize("method", METHODS)
def test_creases_follow_material_boundaries_on_a_flat_surface(gl: GLRenderer, method: str) -> None:
    b = Builder()
    b.doc["materials"] = [
        {"pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0]}},
        {"pbrMetallicRoughness": {"baseColorFactor": [0.0, 0.5, 1.0, 1.0]}},
    ]
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    idx = b.accessor(np.array([0, 1, 2, 0, 2, 3], np.uint16))
    b.mesh(  # two coplanar squares meeting along x = 0
        [
            {
                "attributes": {"POSITION": b.accessor(square - np.float32([1, 0.5, 0]))},
                "indices": idx,
                "material": 0,
            },
            {
                "attributes": {"POSITION": b.accessor(square - np.float32([0, 0.5, 0]))},
                "indices": idx,
                "material": 1,
            },
        ]
    )

    def render(outline: dict[str, Any]) -> np.ndarray:
        doc = {
            "mesh": {"gltf": b.gltf()},
            "camera": {"eye": [0, 0, 3], "projection": "orthographic", "ortho_height": 1.5},
            "image": {"width": 120, "height": 60, "background": [0, 0, 0, 255]},
            "channels": {"color0": {"lighting": False, "material_source": "gltf"}},
            "outline": {"color": RED, "width": 2.0, "method": method, **outline},
        }
        return (_pixels(_final(gl, doc).images["final"]) == RED).all(axis=2)

    lined, plain = render({"crease_angle": 30.0}), render(_silhouette_only(method))
    # the boundary: the middle column, between the squares' outer outlines
    boundary = lined[20:40, 58:62]
    assert boundary.any(axis=1).all()
    assert not plain[20:40, 50:70].any()
    # no line across either square's inside
    assert not lined[20:40, 20:50].any() and not lined[20:40, 70:100].any()


def test_crease_edges_weld_vertices_whose_zeros_differ_in_sign() -> None:
    """A flat-shaded cube's split copies of a corner may carry -0.0 where another copy has
    0.0: they are one position, and all 12 edges are still found."""
    from dataclasses import replace

    from renderer.builtins import builtin
    from renderer.gl.outline import _crease_edges

    cube = builtin("cube", 0)
    positions = cube.positions + 0.5  # corners at 0.0 and 1.0
    signs = np.where(np.random.default_rng(1).random(positions.shape) < 0.5, -0.0, 0.0)
    positions = np.where(positions == 0.0, signs, positions)  # each zero +0.0 or -0.0
    assert (np.signbit(positions) & (positions == 0.0)).any()
    assert (~np.signbit(positions) & (positions == 0.0)).any()
    assert len(_crease_edges(replace(cube, positions=positions), None, 45.0)) == 12


def _voxels() -> dict[str, Any]:
    """Three unit cubes in an L, each face its own four vertices (flat normals, split at every
    edge, as a voxel model's are): the hull opened at every hard edge before its normals were
    welded by position."""
    quads = []
    for ox, oy in ((0, 0), (1, 0), (0, 1)):
        for axis in range(3):
            for side in (0, 1):
                corners = []
                for u, v in ((0, 0), (1, 0), (1, 1), (0, 1)):
                    p = [0.0, 0.0, 0.0]
                    p[axis] = side
                    p[(axis + 1) % 3], p[(axis + 2) % 3] = u, v
                    corners.append([p[0] + ox, p[1] + oy, p[2]])
                n = [0.0, 0.0, 0.0]
                n[axis] = 1.0 if side else -1.0
                if side == 0:
                    corners = corners[::-1]
                quads.append((corners, n))
    positions = [c for q, _ in quads for c in q]
    normals = [n for _, n in quads for _ in range(4)]
    indices = [4 * k + i for k in range(len(quads)) for i in (0, 1, 2, 0, 2, 3)]
    return {"arrays": {"positions": positions, "normals": normals, "indices": indices}}


@pytest.mark.parametrize("eye", [[4.0, 3.0, 5.0], [-3.0, 4.0, 4.0], [5.0, -2.0, 3.0]])
def test_the_hull_is_closed_on_a_hard_edged_mesh(gl: GLRenderer, eye: list[float]) -> None:
    """Issue 36: on split-normal voxels the hull's ink separates the body from the background
    everywhere (no background pixel touches a body pixel), where it showed gaps at the edges."""
    doc = {
        "mesh": _voxels(),
        "camera": {"eye": eye, "target": [0.8, 0.8, 0.5], "fov_y": 40.0},
        "image": {"width": 160, "height": 160, "background": [0, 0, 255, 255]},
        "outline": {"color": RED, "width": 3.0},
        "lights": [{"kind": "directional", "direction": [-0.3, -1, -0.5]}],
        "registers": {"material0": [200, 200, 200, 255], "ambient0": [60, 60, 60, 255]},
    }
    img = _pixels(_final(gl, doc).images["final"])
    background = (img[..., :3] == [0, 0, 255]).all(axis=2)
    ink = (img[..., :3] == [255, 0, 0]).all(axis=2)
    body = ~background & ~ink
    assert body.sum() > 2000 and ink.sum() > 300
    touching = np.zeros_like(body)
    touching[1:] |= body[:-1]
    touching[:-1] |= body[1:]
    touching[:, 1:] |= body[:, :-1]
    touching[:, :-1] |= body[:, 1:]
    gaps = background & touching
    assert gaps.sum() == 0, f"{gaps.sum()} background pixels touch the body"


@pytest.mark.parametrize("downscale", [1, 2])
def test_the_silhouette_rings_the_figure_on_an_opaque_background(
    gl: GLRenderer, downscale: int
) -> None:
    """Issue 36: the silhouette method rings the mesh's coverage, so it draws on an opaque
    background (the page's default) as on a transparent one, where the alpha mask was all
    255 and it drew nothing: the same ring, `width` pixels outside the figure, none inside."""
    base = _sphere(4.0, {"method": "silhouette", "color": RED, "width": 3})
    if downscale > 1:
        base["pixel_art"] = {"downscale": downscale}
    rings = []
    for background in ([0, 0, 0, 0], [0, 0, 255, 255]):
        doc = {**base, "image": {**base["image"], "background": background}}
        img = _pixels(_final(gl, doc).images["final"])
        ink = (img[..., :3] == RED[:3]).all(axis=2) & (img[..., 3] == 255)
        rings.append(ink)
    transparent, opaque = rings
    assert opaque.sum() > 500
    assert (opaque == transparent).mean() > 0.999  # the same ring on either background
