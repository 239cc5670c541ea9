"""Hard cases: each asserts its documented value (semantics.md section 4), not only 'finite'.

The scenes are tests/scenes.HARD_CASES, which the GPU parity tests render too."""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

import numpy as np
import pytest

from schemas.parse import parse_scene
from tests.helpers import IDENTITY_CAMERA, lit, triangle_at, vertex0, view_light
from tests.scenes import HARD_CASES

WHITE = [255, 255, 255, 255]
BLACK_AMBIENT = {"material0": WHITE, "ambient0": [0, 0, 0, 255]}


def run(mesh: dict, lights: list[dict], channel: dict, registers: dict | None = None, **extra):  # type: ignore[no-untyped-def]
    doc = {
        "mesh": mesh,
        "lights": [view_light(**light) for light in lights],
        "channels": lit(**channel),
        "registers": registers or BLACK_AMBIENT,
        **extra,
    }
    return vertex0(doc)


def test_vertex_exactly_at_a_light_uses_the_normal() -> None:
    # L falls back to N and d to 0: clamp diffuse N.N = 1, spot attenuation a0 / k0 = 1
    r = vertex0(HARD_CASES["vertex_at_light"])
    att, dif = r.channels["color0"].lights[0]
    assert (att[0], dif[0]) == (1.0, 1.0)
    assert r.channels["color0"].out[0].tolist() == [255, 255, 255]
    assert np.isfinite(r.channels["color0"].out).all()


def test_vertex_at_spot_light_with_distance_uses_k0() -> None:
    # d = 0: the denominator is k0 alone; x = max(0, N.D) with L = N
    r = run(
        triangle_at([1.0, 1.0, -1.0], [0.0, 0.0, 1.0]),
        [
            {
                "kind": "spot",
                "position": [1.0, 1.0, -1.0],
                "direction": [0.0, 0.0, -1.0],
                "a": [0.25, 0.5, 0.0],
                "k": [2.0, 5.0, 5.0],
            }
        ],
        {"diffuse": "none", "attenuation": "spot"},
    )
    att, _ = r.channels["color0"].lights[0]
    assert att[0] == pytest.approx((0.25 + 0.5 * 1.0) / 2.0)


def test_zero_normal_makes_every_n_dot_term_zero() -> None:
    mesh = triangle_at([0.0, 0.0, -2.0], [0.0, 0.0, 0.0])
    light = {"kind": "point", "position": [0.0, 0.0, 0.0]}
    for diffuse, expected in (("clamp", 0.0), ("signed", 0.0), ("none", 1.0)):
        r = run(mesh, [light], {"diffuse": diffuse, "attenuation": "none"})
        assert r.normal_eye[0].tolist() == [0.0, 0.0, 0.0]
        assert r.channels["color0"].lights[0][1][0] == expected
    # specular attenuation: N.L > 0 fails, so x = 0 and att = a0 / k0
    r = run(
        mesh,
        [
            {
                "kind": "specular",
                "direction": [0.0, 0.0, -1.0],
                "a": [0.5, 1.0, 1.0],
                "k": [2.0, 0.0, 0.0],
            }
        ],
        {"diffuse": "none", "attenuation": "specular"},
    )
    assert r.channels["color0"].lights[0][0][0] == 0.25


def test_all_zero_k_divides_safely() -> None:
    # |den| < 1e-20: att = 1 where the numerator is positive, else 0
    r = vertex0(HARD_CASES["all_zero_k"])
    att = r.channels["color0"].lights[0][0]
    assert att[0] == 1.0  # on the axis: numerator 1 > 0
    assert att[1] == 0.0  # behind the cone: numerator 0
    assert r.channels["color0"].out[:2].tolist() == [[255, 255, 255], [0, 0, 0]]


def test_denominator_vanishing_at_one_vertex() -> None:
    # k = (1, -1, 0): den = 1 - d vanishes at d = 1 exactly; elsewhere it is used as is
    r = vertex0(HARD_CASES["vanishing_denominator"])
    att = r.channels["color0"].lights[0][0]
    assert att.tolist() == [1.0, -1.0, 2.0]
    # att 1 and 2 clamp to S = 1: Lq = 255 passes M = 255; att -1 cancels ambient 100 -> 0
    assert r.channels["color0"].out[:, 0].tolist() == [255, 0, 255]


def test_shininess_zero_is_zero_over_zero() -> None:
    # K = (0, 0, 1): back-facing x = 0 gives 0/0 -> 0 (numerator not > 0); front-facing x^2/x^2 = 1
    r = vertex0(HARD_CASES["shininess_zero"])
    att = r.channels["color0"].lights[0][0]
    assert att[0] == 0.0
    assert att[1] == pytest.approx(1.0)


def test_flat_spot_saturates() -> None:
    # flat, cutoff 30: 1000 (1 - cos 30) = 133.97 times the light on the axis; S clamps to 1
    r = vertex0(HARD_CASES["flat_spot_saturating"])
    total = r.channels["color0"].sum
    assert total is not None
    assert total[0, 0] == pytest.approx(1000 * (1 - math.cos(math.radians(30))) * 64 / 255)
    assert r.channels["color0"].out[0].tolist() == [200, 100, 7]  # Lq = 255 passes M through


def test_signed_diffuse_cancels_ambient() -> None:
    # N.L = -1: S = -128/255, S8 = -128, Lq = 128 - 128 = 0
    r = vertex0(HARD_CASES["signed_cancels_ambient"])
    assert r.channels["color0"].lights[0][1][0] == pytest.approx(-1.0)
    assert r.channels["color0"].out[0].tolist() == [0, 0, 0]


def test_signed_back_light_cancels_front_light() -> None:
    # one light in front (+1) and one behind (-1) of equal colour: they cancel before the clamp
    mesh = triangle_at([0.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    lights = [
        {"kind": "point", "position": [0.0, 0.0, 3.0], "color": [100, 100, 100, 255]},
        {"kind": "point", "position": [0.0, 0.0, -3.0], "color": [100, 100, 100, 255]},
    ]
    r = run(
        mesh,
        lights,
        {"diffuse": "signed", "attenuation": "none"},
        registers={"material0": WHITE, "ambient0": [50, 50, 50, 255]},
    )
    assert r.channels["color0"].sum[0].tolist() == pytest.approx([0.0] * 3, abs=1e-12)  # type: ignore[index]
    assert r.channels["color0"].out[0].tolist() == [(255 * 50) >> 8] * 3


def test_eight_saturating_lights() -> None:
    r = vertex0(HARD_CASES["eight_saturating"])
    assert r.channels["color0"].sum[0].tolist() == [8.0, 8.0, 8.0]  # type: ignore[index]
    assert r.channels["color0"].out[0].tolist() == [10, 20, 30]


def test_far_light_and_huge_k2_stays_finite() -> None:
    # light at |p| = 1e7, mesh at 1e6, k2 = 1e6: den ~ 8.1e19, the light contributes nothing
    r = vertex0(HARD_CASES["far_light_huge_k2"])
    att = r.channels["color0"].lights[0][0]
    assert att[0] == pytest.approx(1.0 / (1.0 + 1e6 * (9e6) ** 2), rel=1e-9)
    assert r.channels["color0"].out[0].tolist() == [(255 * 77) >> 8] * 3
    assert np.isfinite(r.position_eye).all()


def test_denormal_inputs() -> None:
    # a normal of denormal size is a zero normal; a light a denormal away is "on the vertex"
    r = vertex0(HARD_CASES["denormal"])
    assert r.normal_eye[0].tolist() == [0.0, 0.0, 0.0]
    att, dif = r.channels["color0"].lights[0]
    assert dif[0] == 0.0  # zero normal
    assert att[0] == 1.0  # d = 0 fallback: a0 / k0
    assert np.isfinite(r.channels["color0"].out).all()
    # the light's tiny offset reaches the second vertex as an ordinary distance
    assert dif[1] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(("wrap", "texel"), [("clamp", 3), ("repeat", 0), ("mirror", 3)])
def test_colour_255_texgen_under_wraps(wrap: str, texel: int) -> None:
    # full light: c = 255 -> s = 1 exactly -> u = W; clamp and mirror read W-1, repeat texel 0
    ramp = [[[0, 0, 0, 255], [85, 85, 85, 255], [170, 170, 170, 255], [255, 255, 255, 255]]]
    r = run(
        triangle_at([0.0, 0.0, -1.0], [0.0, 0.0, 1.0]),
        [{"kind": "point", "position": [0.0, 0.0, 0.0]}],
        {"diffuse": "none", "attenuation": "none"},
        texgens=[{"source": "color0"}],
        textures=[{"rows": ramp, "wrap": wrap}],
    )
    assert r.channels["color0"].out[0].tolist() == [255, 255, 255]
    assert r.texcoords[0][0].tolist() == [1.0, 1.0]
    assert r.texels[0][0].tolist() == [texel, 0]


def test_lighting_off_passes_the_material_through() -> None:
    r = vertex0(
        {
            "mesh": triangle_at([0.0, 0.0, -1.0], [0.0, 0.0, 1.0]),
            "channels": {"color0": {"lighting": False}},
            "registers": {"material0": [1, 2, 3, 4], "ambient0": [255, 255, 255, 255]},
        }
    )
    assert r.channels["color0"].out[0].tolist() == [1, 2, 3]
    assert r.channels["color0"].sum is None
    assert r.channels["alpha0"].out[0].tolist() == [4]


def test_denormal_denominator_does_not_overflow() -> None:
    # k = (5e-324, 0, 0): |den| < 1e-20 takes the guard; no overflow warning (warnings are errors)
    r = run(
        triangle_at([0.0, 0.0, -1.0], [0.0, 0.0, 1.0]),
        [{"kind": "point", "position": [0.0, 0.0, 0.0], "k": [5e-324, 0.0, 0.0]}],
        {"diffuse": "none", "attenuation": "spot"},
    )
    assert r.channels["color0"].lights[0][0][0] == 1.0


def test_the_cameras_cross_product_is_numpys_bit_for_bit() -> None:
    """schemas.cameras.cross3 replaces np.cross in look_at for speed: the view matrix, and so
    every image, must not change by one bit, at any magnitude, with zeros and signed zeros."""
    from schemas.cameras import cross3

    rng = np.random.default_rng(18)
    specials = np.array([0.0, -0.0, 1.0, -1.0, 1e-310, 1e308, np.inf, np.nan])
    for scale in (1e-300, 1e-8, 1.0, 1e8, 1e300):
        a = rng.standard_normal((2000, 3)) * scale
        b = rng.standard_normal((2000, 3))
        a[:200] = rng.choice(specials, (200, 3))
        for x, y in zip(a, b, strict=True):
            with np.errstate(all="ignore"):
                ours, theirs = cross3(x, y), np.cross(x, y)
            assert ours.dtype == theirs.dtype
            assert ours.tobytes() == theirs.tobytes() or (
                np.isnan(ours).any() and np.array_equal(ours, theirs, equal_nan=True)
            ), (x, y)
    f32 = np.array([0.1, 0.2, 0.3], np.float32)
    assert cross3(f32, f32[::-1]).dtype == np.float32  # other types: numpy's own arithmetic


# ------------------------------------------------------------------- ties, exactly (section 3)


def _exact_out(M: int, A: int, terms: list[tuple[Fraction, int]]) -> int:
    """semantics.md section 3 in exact rational arithmetic: T = sum(att x colour) in units of
    1/255, S8 = floor(clamp(T, -255, 255) + 1/2), Lq = clamp(A + S8, 0, 255), out = the
    console's multiply (M * (Lq + (Lq >> 7))) >> 8."""
    T = sum((att * c for att, c in terms), Fraction(0))
    S8 = math.floor(min(max(T, Fraction(-255)), Fraction(255)) + Fraction(1, 2))
    Lq = min(max(A + S8, 0), 255)
    return (M * (Lq + (Lq >> 7))) >> 8


def _tie_scene(terms: list[tuple[float, int]], M: int, A: int, accuracy: str) -> dict[str, Any]:
    """Point lights in view space, each with a = (att, 0, 0), k = (1, 0, 0), diffuse none: its
    attenuation is exactly att (the point light's D = 0, so x = 0), its colour c in red."""
    return {
        "mesh": triangle_at([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        "lights": [
            view_light(kind="point", position=[0.0, 0.0, 5.0 + k], color=[c, 0, 0, 255], a=[att, 0.0, 0.0], k=[1.0, 0.0, 0.0])
            for k, (att, c) in enumerate(terms)
        ],
        "channels": lit(diffuse="none", attenuation="spot"),
        "registers": {"material0": [M, M, M, 255], "ambient0": [A, 0, 0, 255]},
        "accuracy": accuracy,
    }  # fmt: skip


# every colour under each dyadic attenuation whose product ends in exactly one half, and
# several lights whose products sum to a half
TIES = [
    *[([(att, c)], 255, 111) for att in (0.75, 0.25, 0.375, 0.625) for c in range(1, 256, 2)],
    ([(0.25, 2), (0.25, 4)], 200, 40),  # 0.5 + 1.0 = 1.5
    ([(0.125, 4), (0.125, 8), (0.5, 3)], 255, 100),  # 0.5 + 1 + 1.5 = 3
    ([(0.75, 22)], 255, 111),  # the smallest case: 16.5 -> 17, Lq 128, out 128
    ([(0.375, 3), (0.375, 1)], 131, 127),  # 1.125 + 0.375 = 1.5: S8 2, Lq 129
]


def test_the_reference_tier_rounds_every_crafted_tie_as_exact_arithmetic_does() -> None:
    wrong = []
    for terms, M, A in TIES:
        r = vertex0(_tie_scene(terms, M, A, "reference"), detail=False)
        got = int(r.channels["color0"].out[0][0])
        want = _exact_out(M, A, [(Fraction(att), c) for att, c in terms])
        if got != want:
            wrong.append((terms, M, A, got, want))
    assert not wrong, wrong[:5]
    # the smallest case, by its numbers
    r = vertex0(_tie_scene([(0.75, 22)], 255, 111, "reference"), detail=False)
    assert int(r.channels["color0"].out[0][0]) == 128


def test_the_hardware_tier_rounds_the_crafted_ties_as_the_reference_does(gl: Any) -> None:
    """float32 holds these products and sums exactly, so the GPU meets them too."""
    from service.render import render_document

    for terms, M, A in TIES[-4:] + TIES[:: len(TIES) // 12]:
        doc = _tie_scene(terms, M, A, "hardware")
        doc["camera"] = {"eye": [0.0, 0.0, 3.0]}
        doc["outputs"] = {"images": ["final"], "vertices": True}
        dump = render_document(parse_scene(doc), renderer=gl).vertices
        want = _exact_out(M, A, [(Fraction(att), c) for att, c in terms])
        assert dump is not None and int(dump["color0"][0][0]) == want, (terms, M, A)


# ------------------------------------------------------------- scale-safe vectors (section 4)

HUGE_AND_TINY = [
    ([0.0, 0.0, 1e200], 1.0),  # overflows |n|^2: still (0, 0, 1)
    ([1e200, 0.0, 1e200], math.sqrt(0.5)),  # (1/sqrt 2, 0, 1/sqrt 2): N.L = 1/sqrt 2
    ([1e200, 0.0, 1.0], 1.0 / 1e200),  # mixed scales: (1, 0, 1e-200), N.L = 1e-200
    ([0.0, 0.0, 1e-200], 0.0),  # |n| < 1e-12: the zero normal, every N-dot term 0
    ([0.0, 0.0, 5e-324], 0.0),  # a denormal: the zero normal too
]


@pytest.mark.parametrize(("normal", "nl"), HUGE_AND_TINY)
def test_huge_and_tiny_normals_normalise_scale_safely(normal: list[float], nl: float) -> None:
    """A view-space directional light shining along -z (L = +z): signed diffuse N.L is the
    normal's z over its length, computed here exactly."""
    r = run(
        triangle_at([0.0, 0.0, 0.0], normal),
        [{"kind": "directional", "direction": [0.0, 0.0, -1.0]}],
        {"diffuse": "signed", "attenuation": "none"},
    )
    _, dif = r.channels["color0"].lights[0]
    assert dif[0] == pytest.approx(nl, rel=1e-15, abs=0.0)
    assert np.isfinite(r.channels["color0"].out).all()


@pytest.mark.parametrize("scale", [1e155, 1e200])  # a tiny one is refused as zero
def test_a_huge_or_tiny_light_direction_lights_as_its_unit_direction(scale: float) -> None:
    mesh = triangle_at([0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    channel = {"diffuse": "clamp", "attenuation": "none"}
    unit = run(mesh, [{"kind": "directional", "direction": [-1.0, 0.0, 0.0]}], channel)
    scaled = run(mesh, [{"kind": "directional", "direction": [-scale, 0.0, 0.0]}], channel)
    assert unit.channels["color0"].lights[0][1][0] == 1.0
    assert scaled.channels["color0"].lights[0][1][0] == 1.0
    assert scaled.channels["color0"].out.tolist() == unit.channels["color0"].out.tolist()
    # a specular light along it: its half-angle vector is a unit vector, not zero or NaN
    spec = run(
        mesh,
        [{"kind": "specular", "direction": [-scale, 0.0, -scale], "shininess": 8.0}],
        {"diffuse": "clamp", "attenuation": "specular"},
    )
    assert np.isfinite(spec.channels["color0"].out).all()


def test_a_huge_up_vector_places_the_camera_as_its_direction() -> None:
    from renderer.framing import look_at

    eye, target = np.array([1.0, 2.0, 3.0]), np.zeros(3)
    np.testing.assert_array_equal(
        look_at(eye, target, np.array([0.0, 1e200, 0.0])),
        look_at(eye, target, np.array([0.0, 1.0, 0.0])),
    )


# --------------------------------------------------------------- the smallest cases


def _gpu_colour0(gl: Any, doc: dict[str, Any]) -> np.ndarray:
    from service.render import render_document

    doc = {**doc, "outputs": {"images": ["final"], "vertices": True}}
    dump = render_document(parse_scene(doc), renderer=gl).vertices
    assert dump is not None
    return np.array(dump["color0"], dtype=np.int64)


def test_a_vertex_on_a_world_light_under_a_rotated_camera(gl: Any) -> None:
    """The vertex at (1, 2, 3) and a world-space point light there, seen by a camera turned away
    from the axes. The reference moves both by the same view in float64 and finds them equal
    (L = N, d = 0): clamp diffuse N.N = 1, full light. In float32 the moved light and vertex may
    differ by rounding: section 10 exempts that, so the GPU is held to finiteness and range
    only, and to the reference where float32 sees the coincidence."""
    p = [1.0, 2.0, 3.0]
    doc = {
        "mesh": {"arrays": {"positions": [p, [1.5, 2.0, 3.0], [1.0, 2.5, 3.0]], "normals": [[0.0, 0.6, 0.8]] * 3}},
        "camera": {"eye": [7.0, -3.0, 11.0], "target": [1.0, 2.0, 3.0], "up": [0.3, 1.0, 0.2]},
        "lights": [{"kind": "point", "position": p, "color": [255, 255, 255, 255]}],
        "channels": lit(diffuse="clamp", attenuation="spot"),
        "registers": BLACK_AMBIENT,
    }  # fmt: skip
    r = vertex0(doc)
    att, dif = r.channels["color0"].lights[0]
    # L is N: N.N of a normalised float64 vector, 1 within an ulp
    assert att[0] == 1.0 and dif[0] == pytest.approx(1.0, abs=1e-15)
    assert r.channels["color0"].out[0].tolist() == [255, 255, 255]
    gpu = _gpu_colour0(gl, doc)
    assert ((gpu >= 0) & (gpu <= 255)).all()
    if gpu[0].tolist() != [255, 255, 255]:
        # float32 saw a light a rounding away: L is then some direction, not N (exempt)
        assert gpu[0].min() >= 0


def test_specular_shininess_zero_with_n_dot_h_near_1e_minus_25(gl: Any) -> None:
    """Shininess 0: A = (0, 0, 1), K = (0, 0, 1), so att = x^2 / x^2 with x = N.H ~ 1e-25:
    x^2 = 1e-50 is below the 1e-20 zero-denominator guard, so att = (numerator > 0 ? 1 : 0)
    = 1 exactly in the reference; the GPU's float32 x^2 underflows (exempt), yet stays finite
    and in range."""
    # H for a specular light along -z from a viewer on +z: normalize(-n + (0,0,1)) = (0, 0, 1);
    # a normal tilted so that N.H is about 1e-25
    n = [1.0, 0.0, 1e-25]
    doc = {
        "mesh": triangle_at([0.0, 0.0, 0.0], n),
        "camera": IDENTITY_CAMERA,
        "lights": [view_light(kind="specular", direction=[0.0, 0.0, -1.0], shininess=0.0, color=[200, 200, 200, 255])],
        "channels": lit(diffuse="none", attenuation="specular"),
        "registers": BLACK_AMBIENT,
    }  # fmt: skip
    r = vertex0(doc)
    att, _ = r.channels["color0"].lights[0]
    # N.L > 0 (L = +z, N.z = 1e-25): x = N.H = 1e-25; num = 1e-50 > 0, den = 1e-50 < 1e-20
    assert att[0] == 1.0
    assert r.channels["color0"].out[0].tolist() == [200, 200, 200]
    gpu = _gpu_colour0(gl, doc)
    assert ((gpu >= 0) & (gpu <= 255)).all()


@pytest.mark.parametrize("cutoff", [0.5, 89.5])
def test_spot_cutoffs_near_0_and_90_light_a_vertex_inside_the_cone(gl: Any, cutoff: float) -> None:
    """A vertex on the spot's axis is inside any cone: the `cos` preset gives (x - cr)/(1 - cr)
    = 1 at x = 1 in exact arithmetic; both tiers light it fully."""
    doc = {
        "mesh": triangle_at([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        "camera": IDENTITY_CAMERA,
        "lights": [view_light(kind="spot", position=[0.0, 0.0, 2.0], direction=[0.0, 0.0, -1.0],
                              spot={"cutoff": cutoff, "fn": "cos"}, color=[255, 255, 255, 255])],
        "channels": lit(diffuse="none", attenuation="spot"),
        "registers": BLACK_AMBIENT,
    }  # fmt: skip
    r = vertex0(doc)
    att, _ = r.channels["color0"].lights[0]
    assert att[0] == pytest.approx(1.0, abs=1e-9)
    assert r.channels["color0"].out[0].tolist() == [255, 255, 255]
    assert _gpu_colour0(gl, doc)[0].tolist() == [255, 255, 255]
