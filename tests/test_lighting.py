"""The channel equation and the attenuation and diffuse factors, against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from renderer.gx import presets
from renderer.gx.lighting import attenuation_factor, hardware_multiply, light_geometry
from renderer.scene import Light
from tests.helpers import lit, triangle_at, vertex0, view_light

M_ALL = np.arange(256)


@pytest.mark.parametrize("L", [0, 127, 128, 255])
def test_hardware_multiply_every_m(L: int) -> None:
    got = hardware_multiply(M_ALL, np.full(256, L))
    factor = L + (1 if L >= 128 else 0)  # L + (L >> 7)
    assert got.tolist() == [(m * factor) // 256 for m in range(256)]
    if L == 255:
        assert got.tolist() == M_ALL.tolist()  # full light passes M through unchanged
    if L == 0:
        assert not got.any()


def test_hardware_multiply_spot_values() -> None:
    m = np.array([255, 255, 100, 1])
    assert hardware_multiply(m, np.array([128, 127, 128, 255])).tolist() == [128, 126, 50, 1]


# One vertex at the origin with normal +z; a light at (0, 3, 4): d = 5, L = (0, .6, .8), N.L = .8
P = [0.0, 3.0, 4.0]
TOWARD_ORIGIN = [0.0, -0.6, -0.8]


def _one(
    light: dict, channel: dict, normal: list[float] | None = None, registers: dict | None = None
):  # type: ignore[no-untyped-def]
    doc = {
        "mesh": triangle_at([0.0, 0.0, 0.0], normal or [0.0, 0.0, 1.0]),
        "lights": [view_light(**light)],
        "channels": lit(**channel),
        "registers": registers or {"material0": [255, 255, 255, 255], "ambient0": [0, 0, 0, 255]},
    }
    r = vertex0(doc)
    det = r.channels["color0"]
    att, dif = det.lights[0]
    return float(att[0]), float(dif[0]), det.out[0].tolist(), det.sum[0].tolist()  # type: ignore[union-attr]


SPOT = {
    "kind": "spot",
    "position": P,
    "direction": TOWARD_ORIGIN,  # the vertex is on the axis: x = L.D = 1
    "color": [200, 100, 50, 255],
    "spot": {"cutoff": 60.0, "fn": "cos"},  # cr = .5: a = (-1, 2, 0), num = 1 at x = 1
    "distance": {"ref_distance": 5.0, "ref_brightness": 0.5, "fn": "gentle"},  # k = (1, .2, 0)
}
POINT = {"kind": "point", "position": P, "color": [200, 100, 50, 255]}


@pytest.mark.parametrize(
    ("diffuse", "attenuation", "light", "normal", "att", "dif"),
    [
        ("none", "none", POINT, None, 1.0, 1.0),
        ("signed", "none", POINT, None, 1.0, 0.8),
        ("clamp", "none", POINT, None, 1.0, 0.8),
        ("signed", "none", POINT, [0.0, 0.0, -1.0], 1.0, -0.8),
        ("clamp", "none", POINT, [0.0, 0.0, -1.0], 1.0, 0.0),
        ("none", "spot", SPOT, None, 0.5, 1.0),  # 1 / (1 + .2 * 5): exactly b at r
        ("signed", "spot", SPOT, None, 0.5, 0.8),
        ("clamp", "spot", SPOT, None, 0.5, 0.8),
        # a point light has D = 0, so the angle term sees x = 0: a0 / k0 = 1
        ("clamp", "spot", POINT, None, 1.0, 0.8),
        # specular attenuation with a point light: x = max(0, N.D) = 0 -> a0/k0 = 1
        ("none", "specular", POINT, None, 1.0, 1.0),
        ("signed", "specular", POINT, [0.0, 0.0, -1.0], 1.0, -0.8),
        ("clamp", "specular", POINT, [0.0, 0.0, -1.0], 1.0, 0.0),
    ],
)
def test_diffuse_attenuation_pairs(
    diffuse: str, attenuation: str, light: dict, normal: list[float] | None, att: float, dif: float
) -> None:
    got_att, got_dif, out, total = _one(
        light, {"diffuse": diffuse, "attenuation": attenuation}, normal
    )
    assert got_att == pytest.approx(att, abs=1e-12)
    assert got_dif == pytest.approx(dif, abs=1e-12)
    c = np.array([200, 100, 50]) / 255.0
    assert total == pytest.approx((att * dif * c).tolist(), abs=1e-12)
    lq = [max(0, min(255, math.floor(min(max(att * dif * x, -1), 1) * 255 + 0.5))) for x in c]
    assert out == [(255 * (q + (q >> 7))) >> 8 for q in lq]  # material 255, ambient 0


def test_channel_equation_with_material_and_ambient() -> None:
    # S = 200/255 -> S8 = 200; Lq = 10 + 200 = 210; out = (100 * 211) >> 8 = 82
    _, _, out, _ = _one(
        {"kind": "point", "position": [0.0, 0.0, 5.0], "color": [200, 200, 200, 255]},
        {"diffuse": "none", "attenuation": "none"},
        registers={"material0": [100, 255, 0, 255], "ambient0": [10, 10, 10, 255]},
    )
    assert out == [82, 210, 0]


def test_specular_light_hand_computed() -> None:
    # direction n = (0, -1, -1)/sqrt2: H = normalize(-n + z) = (0, sin 22.5, cos 22.5),
    # x = N.H = cos 22.5; shininess 16: att = x^2 / (8 - 7 x^2)
    x = math.cos(math.radians(22.5))
    expected = x * x / (8 - 7 * x * x)
    att, dif, out, _ = _one(
        {"kind": "specular", "direction": [0.0, -1.0, -1.0], "shininess": 16.0},
        {"diffuse": "none", "attenuation": "specular"},
    )
    assert att == pytest.approx(expected, rel=1e-12)
    assert dif == 1.0
    q = math.floor(expected * 255 + 0.5)
    assert out == [(255 * (q + (q >> 7))) >> 8] * 3


def test_directional_light_hand_computed() -> None:
    # direction (0, 0, -1): the light sits at 2^20 on +z, L ~ (0, 0, 1), N.L ~ 1
    att, dif, out, _ = _one(
        {"kind": "directional", "direction": [0.0, -1.0, -1.0], "color": [255, 255, 255, 255]},
        {"diffuse": "clamp", "attenuation": "spot"},
    )
    assert att == 1.0
    assert dif == pytest.approx(math.sqrt(0.5), abs=1e-9)
    q = math.floor(math.sqrt(0.5) * 255 + 0.5)  # 180
    assert out == [(255 * (q + 1)) >> 8] * 3


@pytest.mark.parametrize(
    ("kind", "space", "pos", "dirn", "P", "D"),
    [
        ("point", "view", [1.0, 2.0, 3.0], None, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0)),
        ("spot", "view", [1.0, 2.0, 3.0], [0.0, 0.0, -2.0], (1.0, 2.0, 3.0), (0.0, 0.0, 1.0)),
        ("directional", "view", None, [0.0, -3.0, 0.0], (0.0, 2.0**20, 0.0), (0.0, 1.0, 0.0)),
        ("specular", "view", None, [0.0, 0.0, -1.0], (0.0, 0.0, 2.0**20), (0.0, 0.0, 1.0)),
        # degenerate half vector (n = +z): H = 0 (gx_semantics.md hard case 13)
        ("specular", "view", None, [0.0, 0.0, 1.0], (0.0, 0.0, -(2.0**20)), (0.0, 0.0, 0.0)),
    ],
)
def test_light_kind_registers(
    kind: str, space: str, pos: list[float] | None, dirn: list[float] | None, P: tuple, D: tuple
) -> None:
    from schemas.boundary import make_light
    from schemas.scene import Light as DocLight

    light = make_light(0, DocLight(kind=kind, space=space, position=pos, direction=dirn), np.eye(4))  # type: ignore[arg-type]
    assert light.position == pytest.approx(P)
    assert light.direction == pytest.approx(D)


def test_world_lights_move_with_the_view() -> None:
    from schemas.boundary import make_light
    from schemas.cameras import look_at
    from schemas.scene import Light as DocLight

    view = look_at(np.array([0.0, 0.0, 5.0]), np.zeros(3), np.array([0.0, 1.0, 0.0]))
    light = make_light(
        0, DocLight(kind="spot", position=[0.0, 0.0, 1.0], direction=[1.0, 0.0, 0.0]), view
    )
    assert light.position == pytest.approx((0.0, 0.0, -4.0))
    assert light.direction == pytest.approx((-1.0, 0.0, 0.0))


def _spot_att(fn: str, cutoff: float, x: float) -> float:
    a = presets.spot_coefficients(fn, cutoff)
    # light at the origin looking down -z; the vertex at unit distance with L.D = x
    D = (0.0, 0.0, 1.0)  # the reversed direction register
    s = math.sqrt(max(0.0, 1 - x * x))
    pos = np.array([[s, 0.0, -x]])
    light = Light("spot", (255, 255, 255, 255), (0.0, 0.0, 0.0), D, a, (1.0, 0.0, 0.0))
    normal = np.array([[0.0, 0.0, 1.0]])
    return float(attenuation_factor(light_geometry(pos, normal, light), normal, light, "spot")[0])


@pytest.mark.parametrize(
    ("fn", "at_axis", "at_cutoff"),
    [
        ("off", 1.0, 1.0),
        ("flat", None, 0.0),  # 1000 (1 - cr) on the axis
        ("cos", 1.0, 0.0),
        ("cos2", 1.0, 0.0),
        ("sharp", 1.0, 0.0),
        ("ring1", 0.0, 0.0),
        ("ring2", 0.0, 1.0),  # 1 - 2 = -1 clamps to 0 on the axis
    ],
)
@pytest.mark.parametrize("cutoff", [30.0, 45.0, 90.0])
def test_spot_presets(fn: str, at_axis: float | None, at_cutoff: float, cutoff: float) -> None:
    cr = math.cos(math.radians(cutoff))
    axis = 1000 * (1 - cr) if at_axis is None else at_axis
    assert _spot_att(fn, cutoff, 1.0) == pytest.approx(axis, abs=1e-9)
    assert _spot_att(fn, cutoff, cr) == pytest.approx(at_cutoff, abs=1e-6)


def test_ring1_peaks_at_mid_angle() -> None:
    cr = math.cos(math.radians(40.0))
    assert _spot_att("ring1", 40.0, (1 + cr) / 2) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("fn", ["gentle", "medium", "steep"])
@pytest.mark.parametrize(("r", "b"), [(1.0, 0.5), (2.5, 0.25), (10.0, 0.9)])
def test_distance_presets_exactly_b_at_r(fn: str, r: float, b: float) -> None:
    k = presets.distance_coefficients(fn, r, b)
    light = Light(
        "spot", (255, 255, 255, 255), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), k
    )
    pos = np.array([[0.0, r, 0.0], [0.0, 2 * r, 0.0]])
    normal = np.zeros((2, 3))
    att = attenuation_factor(light_geometry(pos, normal, light), normal, light, "spot")
    assert att[0] == pytest.approx(b, rel=1e-12)
    assert att[1] < b  # and it falls off beyond r


def test_distance_off_is_one() -> None:
    assert presets.distance_coefficients("off", 3.0, 0.2) == (1.0, 0.0, 0.0)


def test_only_masked_lights_and_lit_channels_cost_work(monkeypatch: pytest.MonkeyPatch) -> None:
    # demand 3: a disabled light or channel costs nothing; geometry is computed once per light
    import renderer.gx.lighting as lighting

    calls: list[tuple[float, float, float]] = []
    real = lighting.light_geometry

    def counting(position, normal, light):  # type: ignore[no-untyped-def]
        calls.append(light.position)
        return real(position, normal, light)

    monkeypatch.setattr(lighting, "light_geometry", counting)
    lights = [view_light(kind="point", position=[float(i), 0.0, 5.0]) for i in range(8)]
    doc = {
        "mesh": triangle_at([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        "lights": lights,
        "channels": {
            "color0": {"lights": [3]},
            "alpha0": {"lighting": True, "lights": [3], "diffuse": "signed"},
            "color1": {"lighting": False, "lights": [0, 1, 2]},
        },
    }
    vertex0(doc)
    assert calls == [(3.0, 0.0, 5.0)]  # light 3 once, shared by two channels; no other light
