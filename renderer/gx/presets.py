"""Light presets to registers (semantics.md section 5; libogc/SDK recipes in
research/gx_semantics.md section 3.4)."""

from __future__ import annotations

import math

Vec3 = tuple[float, float, float]

LARGE = -(2.0**20)  # libogc's far distance on GameCube builds (HW_DOL), gx_semantics.md 3.4


def _over(num: float, den: float) -> float:
    """num / den, infinite where den underflowed to zero: a reference distance of 1e-300 squares
    to 0 and a cutoff of 1e-7 degrees has 1 - cos = 0. The caller's bound on coefficients then
    refuses the light by name (a 422), where the division raised (a 500)."""
    if den == 0.0:
        return 0.0 if num == 0.0 else math.copysign(math.inf, num)
    return num / den


def spot_coefficients(fn: str, cutoff_deg: float) -> Vec3:
    """(a0, a1, a2) of the angle attenuation. `sharp` follows the console SDK (a0 divided by q);
    libogc's version lacks the /q and has no visible cutoff (gx_semantics.md 3.4)."""
    if fn == "off":
        return (1.0, 0.0, 0.0)
    cr = math.cos(math.radians(cutoff_deg))
    if fn == "flat":
        return (-1000.0 * cr, 1000.0, 0.0)
    one = 1.0 - cr
    q = one * one
    if fn == "cos":
        return (_over(-cr, one), _over(1.0, one), 0.0)
    if fn == "cos2":
        return (0.0, _over(-cr, one), _over(1.0, one))
    if fn == "sharp":
        return (_over(cr * (cr - 2.0), q), _over(2.0, q), _over(-1.0, q))
    if fn == "ring1":
        return (_over(-4.0 * cr, q), _over(4.0 * (1.0 + cr), q), _over(-4.0, q))
    if fn == "ring2":
        return (1.0 - _over(2.0 * cr * cr, q), _over(4.0 * cr, q), _over(-2.0, q))
    raise ValueError(f"unknown spot function {fn!r}")


def distance_coefficients(fn: str, ref_distance: float, ref_brightness: float) -> Vec3:
    """(k0, k1, k2): each preset makes the attenuation exactly b at distance r."""
    r, b = ref_distance, ref_brightness
    if fn == "off":
        return (1.0, 0.0, 0.0)
    if fn == "gentle":
        return (1.0, _over(1.0 - b, b * r), 0.0)
    if fn == "medium":
        return (1.0, _over(0.5 * (1.0 - b), b * r), _over(0.5 * (1.0 - b), b * r * r))
    if fn == "steep":
        return (1.0, 0.0, _over(1.0 - b, b * r * r))
    raise ValueError(f"unknown distance function {fn!r}")


def shininess_coefficients(s: float) -> tuple[Vec3, Vec3]:
    """GX_InitLightShininess: A = (0, 0, 1), K = (s/2, 0, 1 - s/2)."""
    return (0.0, 0.0, 1.0), (s / 2.0, 0.0, 1.0 - s / 2.0)


def _normalize(v: Vec3) -> Vec3:
    """Scale-safe (semantics.md section 4): a vector whose squared length overflows or
    underflows is first divided by its largest absolute component, so a direction of
    (1e155, 0, 0) is (1, 0, 0), not a zero vector; others take the direct quotient."""
    sq = sum(x * x for x in v)
    if not (1e-290 < sq < math.inf):
        m = max(abs(x) for x in v)
        if m == 0.0:
            return (0.0, 0.0, 0.0)
        v = (v[0] / m, v[1] / m, v[2] / m)
        sq = sum(x * x for x in v)
    n = math.sqrt(sq)
    return (v[0] / n, v[1] / n, v[2] / n)


def position_and_direction(
    kind: str, position_eye: Vec3 | None, direction_eye: Vec3 | None
) -> tuple[Vec3, Vec3]:
    """The P and D registers from eye-space inputs (semantics.md section 5)."""
    if kind == "point":
        assert position_eye is not None
        return position_eye, (0.0, 0.0, 0.0)
    assert direction_eye is not None
    n = _normalize(direction_eye)
    reverse = (-n[0], -n[1], -n[2])
    if kind == "spot":
        assert position_eye is not None
        return position_eye, reverse
    far = (LARGE * n[0], LARGE * n[1], LARGE * n[2])
    if kind == "directional":
        return far, reverse
    # specular: the half-angle vector for a viewer on +z (GX_InitSpecularDir); 0 if degenerate
    h = (-n[0], -n[1], 1.0 - n[2])
    hn = math.sqrt(sum(x * x for x in h))
    return far, ((h[0] / hn, h[1] / hn, h[2] / hn) if hn > 1e-12 else (0.0, 0.0, 0.0))
