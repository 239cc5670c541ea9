"""Cast shadows (issue 36): a box over a ground plane, seen from straight above, casts the
shadow that the light's direction (or position) predicts, computed here by projecting the box's
corners onto the plane; the three tiers read one map; a scene without shadows keeps its key and
bytes; the frames of a sheet share a pose's map; bad requests are refused by name."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from renderer import shadergen
from renderer.gl import GLRenderer, shadows
from schemas.boundary import to_render_scene
from schemas.parse import SceneInvalid, parse_scene
from service.render import render_document, render_frames
from tests.shapes import arrays, box
from tests.test_outline import _pixels

SIZE, HALF = 512, 4.0  # the image's pixels over the plane's [-4, 4] x [-4, 4], seen from above
WHITE = [255, 255, 255, 255]


def _scene(
    occluder: tuple[list[float], list[float]],
    light: dict[str, Any],
    accuracy: str = "hardware",
    shadows: Any = True,
) -> dict[str, Any]:
    """The ground plane (a thin box, top at y = 0) and the occluder, seen from straight above
    through an orthographic lens, lit by `light` in COLOR0 with neither diffuse nor distance
    attenuation: each pixel's grey is the shadow term x 255 (semantics.md section 3 with a
    white material and no ambient)."""
    return {
        "mesh": arrays(box([-HALF, -0.05, -HALF], [HALF, 0.0, HALF]), box(*occluder)),
        "camera": {
            "eye": [0.0, 10.0, 0.0],
            "target": [0.0, 0.0, 0.0],
            "up": [0.0, 0.0, -1.0],
            "projection": "orthographic",
            "ortho_height": 2 * HALF,
        },
        "image": {"width": SIZE, "height": SIZE, "background": [0, 0, 255, 255]},
        "lights": [{**light, "shadows": shadows}],
        "channels": {"color0": {"lighting": True, "diffuse": "none", "attenuation": "none"}},
        "registers": {"material0": WHITE, "ambient0": [0, 0, 0, 255]},
        "accuracy": accuracy,
        "outputs": {"vertices": False},
    }


def _projected(occluder: tuple[list[float], list[float]], light: dict[str, Any]) -> np.ndarray:
    """The occluder's corners cast onto the plane y = 0 along the light's rays, as (x, z)."""
    lo, hi = occluder
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    if light["kind"] == "directional":
        d = np.array(light["direction"], dtype=float)
        hit = corners - (corners[:, 1:2] / d[1]) * d
    else:
        p = np.array(light["position"], dtype=float)
        hit = p + (corners - p) * (p[1] / (p[1] - corners[:, 1:2]))
    return hit[:, [0, 2]]


def _hull(points: np.ndarray) -> np.ndarray:
    """The convex hull, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(map(tuple, points))

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2:
                (ax, ay), (bx, by) = out[-2], out[-1]
                if (bx - ax) * (p[1] - ay) - (by - ay) * (p[0] - ax) > 0:
                    break
                out.pop()
            out.append(p)
        return out[:-1]

    return np.array(half(pts) + half(pts[::-1]))


def _inside(hull: np.ndarray) -> np.ndarray:
    """Which pixels' centres lie in the convex polygon (image row 0 at z = -4, as the camera's
    up is -z; column 0 at x = -4)."""
    c = -HALF + (np.arange(SIZE) + 0.5) * (2 * HALF / SIZE)
    x, z = np.meshgrid(c, c)
    inside = np.ones((SIZE, SIZE), dtype=bool)
    for k in range(len(hull)):
        (ax, az), (bx, bz) = hull[k], hull[(k + 1) % len(hull)]
        inside &= (bx - ax) * (z - az) - (bz - az) * (x - ax) >= 0
    return inside


def _area(hull: np.ndarray) -> float:
    x, z = hull[:, 0], hull[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(z, -1)) - np.dot(z, np.roll(x, -1))))


def _shadow(doc: dict[str, Any]) -> np.ndarray:
    """The pixels whose shadow term is below 1/2: the light's rays hit the occluder there."""
    img = _pixels(render_document(parse_scene(doc)).images["final"])
    assert (img[..., 0] == img[..., 2]).all()  # greys: the plane covers the image
    return img[..., 0] < 128


CASES = {
    # the cube's shadow falls beside it, so that the view from above sees all of it
    "directional, 45 degrees": (
        ([-0.5, 1.5, -0.5], [0.5, 2.5, 0.5]),
        {"kind": "directional", "direction": [1.0, -1.0, 0.0]},
    ),
    "directional, oblique": (
        ([-0.5, 3.0, -0.5], [0.5, 4.0, 0.5]),
        {"kind": "directional", "direction": [1.0, -1.5, 0.5]},
    ),
    "point light above": (
        ([-0.5, 2.0, -0.5], [0.5, 2.05, 0.5]),
        {"kind": "point", "position": [-2.0, 4.0, 0.0]},
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_box_over_a_plane_casts_the_shadow_the_light_predicts(case: str) -> None:
    occluder, light = CASES[case]
    hull = _hull(_projected(occluder, light))
    predicted = _inside(hull)
    pixel_area = (2 * HALF / SIZE) ** 2
    masks = {}
    for accuracy, pcf in (("hardware", 3), ("reference", 3), ("fast", 3), ("hardware", 1)):
        got = _shadow(_scene(occluder, light, accuracy, {"pcf": pcf}))
        masks[accuracy, pcf] = got
        area = got.sum() * pixel_area
        assert abs(area - _area(hull)) <= 0.02 * _area(hull), (accuracy, pcf, area, _area(hull))
        # and where it is predicted: the pixels that disagree lie along its outline
        assert (got ^ predicted).sum() <= 0.02 * predicted.sum(), (accuracy, pcf)
    # one map read by every tier: the reference tier (float64 lighting) and the hardware tier
    # shade the same pixels in shadow
    assert (masks["hardware", 3] ^ masks["reference", 3]).sum() <= 0.001 * SIZE * SIZE
    # PCF softens the edge: partly lit pixels (greys between) with 3 x 3 taps, none with 1
    img = {
        pcf: _pixels(
            render_document(parse_scene(_scene(occluder, light, "hardware", {"pcf": pcf}))).images[
                "final"
            ]
        )[..., 0]
        for pcf in (1, 3)
    }
    assert ((img[1] > 0) & (img[1] < 255)).sum() == 0
    assert ((img[3] > 0) & (img[3] < 255)).sum() > 100


def _count_maps(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """A list that gains an item for each shadow map the renderer draws from now on."""
    drawn: list[int] = []
    real = GLRenderer._draw_map

    def counting(self: Any, *args: Any) -> Any:
        drawn.append(1)
        return real(self, *args)

    monkeypatch.setattr(GLRenderer, "_draw_map", counting)
    return drawn


def test_no_shadows_means_the_same_key_bytes_and_no_map(monkeypatch: pytest.MonkeyPatch) -> None:
    occluder, light = CASES["directional, 45 degrees"]
    plain = _scene(occluder, light)
    plain["lights"] = [light]
    plain["lighting_rate"] = "pixel"
    off = {**plain, "lights": [{**light, "shadows": False}]}
    drawn = _count_maps(monkeypatch)
    keys = [shadergen.make_key(to_render_scene(parse_scene(d))) for d in (plain, off)]
    assert keys[0] == keys[1] and keys[0].canonical() == keys[1].canonical()
    assert "shadows" not in keys[0].canonical()  # the key of every scene before shadows
    outs = [render_document(parse_scene(d)).images["final"] for d in (plain, off)]
    assert outs[0] == outs[1] and not drawn
    # a shadowed light that no lit channel uses costs nothing either: no map, no code
    unused = {
        **plain,
        "lights": [light, {**light, "shadows": True}],
        "channels": {"color0": {"lighting": True, "lights": [0], "attenuation": "none"}},
    }
    key = shadergen.make_key(to_render_scene(parse_scene(unused)))
    assert key.shadows == () and "shadow" not in (shadergen.generate(key).fragment or "")
    render_document(parse_scene(unused))
    assert not drawn
    # with it: code for that light alone, and one map
    shadowed = {**plain, "lights": [light, {**light, "shadows": True}]}
    scene = to_render_scene(parse_scene(shadowed))
    assert scene.channels[0].lights == (0, 1)  # COLOR0 lights with every light
    key = shadergen.make_key(scene)
    src = shadergen.generate(key).fragment or ""
    assert [sk.light for sk in key.shadows] == [1] and "shadow1(" in src and "shadow0" not in src
    assert "shadows" in key.canonical() and key.digest() != keys[0].digest()
    render_document(parse_scene(shadowed))
    assert len(drawn) == 1


def test_a_sheets_directions_share_one_map_a_pose(monkeypatch: pytest.MonkeyPatch) -> None:
    """A turntable of one pose with a light fixed in the world draws one map for its four
    frames; with the camera-relative light, each direction is another light and has its own."""
    occluder, light = CASES["directional, 45 degrees"]
    drawn = _count_maps(monkeypatch)
    for space, maps in (("world", 1), ("view", 4)):
        doc = _scene(occluder, {**light, "space": space})
        del doc["camera"]
        doc["image"] = {"width": 64, "height": 64}
        doc["turntable"] = {"frames": 4, "elevation": 30.0}
        drawn.clear()
        _, frames = render_frames(parse_scene(doc))
        assert len(frames) == 4 and len(drawn) == maps, space
        # the shadow shows in every frame: pixels of the plane with no light
        for f in frames:
            assert (f.images["final"][..., 0] < 128).sum() > 20
        # a request keeps a few maps at most (the oldest released): the same frames with one
        monkeypatch.setattr(shadows, "KEPT_MAPS", 1)
        _, again = render_frames(parse_scene(doc))
        monkeypatch.undo()
        drawn = _count_maps(monkeypatch)
        for a, b in zip(frames, again, strict=True):
            assert np.array_equal(a.images["final"], b.images["final"]), space


def test_the_map_follows_the_image_and_bias_rule() -> None:
    occluder, light = CASES["directional, 45 degrees"]
    scene = to_render_scene(parse_scene(_scene(occluder, light)))
    opts = scene.lights[0].shadows
    assert opts is not None and opts.size is None and opts.pcf == 3 and opts.bias == 3.0
    assert shadows.map_size(scene, opts) == 2 * SIZE
    assert scene.lighting_rate == "pixel"  # a shadowed light lights per pixel by default


@pytest.mark.parametrize(
    ("doc", "loc"),
    [
        (
            {
                "lights": [{"kind": "directional", "direction": [0, -1, 0], "shadows": True}],
                "lighting_rate": "vertex",
            },
            ["lights", 0, "shadows"],
        ),
        (
            {"lights": [{"kind": "directional", "direction": [0, -1, 0], "shadows": {"pcf": 2}}]},
            ["lights", 0, "shadows"],
        ),
        (
            {
                "lights": [
                    {"kind": "directional", "direction": [0, -1, 0], "shadows": {"size": 8192}}
                ]
            },
            ["lights", 0, "shadows"],
        ),
        (
            {
                "lights": [{"kind": "directional", "direction": [0, -1, 0]}],
                "look": {"shadows": True},
            },
            ["look", "shadows"],
        ),
        ({"look": {"shadows": True, "rate": "vertex"}}, ["look", "shadows"]),
    ],
)
def test_shadow_requests_that_cannot_be_drawn_are_refused_by_name(
    doc: dict[str, Any], loc: list[Any]
) -> None:
    with pytest.raises(SceneInvalid) as exc:
        parse_scene({"mesh": {"builtin": "cube"}, **doc})
    assert any(e["loc"][: len(loc)] == loc for e in exc.value.errors), exc.value.errors


def test_the_look_shadows_its_own_light_and_the_highlights() -> None:
    doc = parse_scene(
        {
            "mesh": {"builtin": "cube"},
            "look": {"light": [1, -1, -1], "highlight": {}, "shadows": {"pcf": 5}},
        }
    )
    options = [light.shadow_options() for light in doc.lights]
    assert len(options) == 2 and all(o is not None and o.pcf == 5 for o in options)
    again = parse_scene(doc.filled())
    assert again.lighting_rate == "pixel" and again.lights == doc.lights


def test_the_maps_are_charged_to_the_request_and_refused_by_name() -> None:
    """A 4096-texel map is 64 MiB: a request whose maps pass its memory budget is a 413 naming
    the light's shadows, before anything is drawn; the same scene without shadows fits."""
    from renderer.budget import Budget
    from renderer.errors import LimitError
    from service.render import charge_frames

    occluder, light = CASES["directional, 45 degrees"]
    doc = parse_scene(_scene(occluder, light, shadows={"size": 4096}))
    with pytest.raises(LimitError) as exc:
        charge_frames(doc, Budget(48 << 20), "image/png")
    assert exc.value.loc == ("lights", 0, "shadows") and "shadow map" in str(exc.value)
    charge_frames(parse_scene({**_scene(occluder, light), "lights": [light]}), Budget(48 << 20))
    # through the app: the 413 problem names the field
    from fastapi.testclient import TestClient

    from service.http.app import create_app
    from service.settings import Settings

    app = create_app(Settings(request_memory_bytes=48 << 20))
    with TestClient(app, base_url="http://localhost") as client:
        r = client.post("/v1/render", json=_scene(occluder, light, shadows={"size": 4096}))
    assert r.status_code == 413, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["errors"][0]["loc"] == ["lights", 0, "shadows"]
