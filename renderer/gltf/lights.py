"""KHR_lights_punctual: the file's lights, placed by their nodes, and their GX registers.

glTF lights (the extension's specification):

* colour (linear RGB) times `intensity`: lux for directional lights, candela for point and
  spot lights, whose illuminance falls as intensity / d^2, windowed to zero at `range` by the
  recommended `clamp(1 - (d / range)^4, 0, 1)`;
* spot lights: `((cos(angle) - cos(outer)) / (cos(inner) - cos(outer)))`, clamped to [0, 1] and
  squared, the angle measured from the light's -Z;
* a light shines along its node's -Z, from its node's world position.

GX lights (semantics.md sections 4-5): a colour register C (8 bits) times
`max(0, a0 + a1 x + a2 x^2) / (k0 + k1 d + k2 d^2)`, x the cosine from the spot axis.

The translation, each fit documented with its error:

* **Exposure.** One factor E for the whole file makes its brightest light full scale at the
  model: E = 1 / max(1, the largest directional intensity, the largest intensity / d^2 of a
  point or spot light at the model's bounding-box centre). A light's illuminance times E,
  clamped to 1, is what 8 bits can hold.
* **Directional**: C = round(255 * colour * min(1, E * intensity)); no attenuation. Exact up to
  the clamp.
* **Point and spot, distance**: C = round(255 * colour) and k = (0, 0, 1 / (E * intensity)), so
  C * att = 255 * colour * E * intensity / d^2 exactly (the GX sum saturates where a viewer's
  output clips). Without `range` this is glTF's law exactly. With `range`, (k1, k2) are instead
  fitted to the windowed law, minimising the largest error of the attenuation clamped to [0, 1]
  over (0, range] (a grid search); `distance_fit` reports that error (0.01 for range 10 with
  E x intensity 1; large only where the window cuts in close to the light, range^2 near
  E x intensity).
* **Spot, angle**: the GX polynomial cannot clamp at the outer cone from above, so it is fitted:
  a quadratic that is zero at a root r near cos(outer), (x - r)(p + s x), least squares to the
  glTF curve over [r, 1] for each r on a grid, keeping the r with the smallest largest error of
  max(0, q) against the curve over x in [0, 1]. `spot_fit` reports that error: 0.09 of full
  scale for a 0 / 45 degree cone, about 0.12 for other soft penumbras, up to 0.63 for a hard
  edge (inner close to outer), which no quadratic follows.

A warning names every light whose fit errs by more than WARN_ERROR of full scale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.errors import MeshError
from renderer.gltf.container import Gltf, as_array, as_object
from renderer.mesh import FileLight

F64 = NDArray[np.float64]
EXTENSION = "KHR_lights_punctual"
MAX_GX_LIGHTS = 8
WARN_ERROR = 0.15  # of full scale: above the soft-penumbra spot fits, below a hard edge's


@dataclass(frozen=True)
class GxLight:
    """A file light as GX registers (before the move into eye space)."""

    kind: str  # "directional", "point" or "spot" (GX kinds of those names)
    color: tuple[int, int, int, int]
    position: tuple[float, float, float] | None
    direction: tuple[float, float, float] | None
    a: tuple[float, float, float]
    k: tuple[float, float, float]


def _number(v: Any, loc: tuple[str | int, ...], lo: float, hi: float = math.inf) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise MeshError("must be a finite number", loc)
    if not lo <= float(v) <= hi:
        raise MeshError(f"must lie in [{lo:g}, {hi:g}]", loc)
    return float(v)


def file_light(g: Gltf, index: Any, world: F64, node_loc: tuple[str | int, ...]) -> FileLight:
    """The file's light `index` as the node with world matrix `world` places it."""
    ext = as_object(g.doc.get("extensions", {}), ("mesh", "extensions"))
    root = as_object(ext.get(EXTENSION, {}), ("mesh", "extensions", EXTENSION))
    lights = as_array(root.get("lights", []), ("mesh", "extensions", EXTENSION, "lights"))
    if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(lights):
        raise MeshError(
            f"names light {index!r}; the file has {len(lights)}",
            (*node_loc, "extensions", EXTENSION, "light"),
        )
    loc: tuple[str | int, ...] = ("mesh", "extensions", EXTENSION, "lights", index)
    light = as_object(lights[index], loc)
    kind = light.get("type")
    if kind not in ("directional", "point", "spot"):
        raise MeshError("must be directional, point or spot", (*loc, "type"))
    colour = light.get("color", [1.0, 1.0, 1.0])
    if not isinstance(colour, list) or len(colour) != 3:
        raise MeshError("must be 3 numbers", (*loc, "color"))
    rgb = tuple(_number(c, (*loc, "color"), 0.0, 1.0) for c in colour)
    intensity = _number(light.get("intensity", 1.0), (*loc, "intensity"), 0.0, 1e12)
    rng = light.get("range")
    if rng is not None:
        rng = _number(rng, (*loc, "range"), 1e-9, 1e12)
    inner, outer = 0.0, math.pi / 4
    if kind == "spot":
        spot = as_object(light.get("spot", {}), (*loc, "spot"))
        outer = _number(
            spot.get("outerConeAngle", math.pi / 4),
            (*loc, "spot", "outerConeAngle"),
            0.0,
            math.pi / 2,
        )
        inner = _number(
            spot.get("innerConeAngle", 0.0), (*loc, "spot", "innerConeAngle"), 0.0, outer
        )
        if outer <= 0.0:
            raise MeshError("must be above 0", (*loc, "spot", "outerConeAngle"))
    axis = -world[:3, 2]
    n = float(np.linalg.norm(axis))
    if not n > 1e-12:
        raise MeshError("the light's node transform is degenerate", node_loc)
    d = axis / n
    p = world[:3, 3]
    return FileLight(
        kind,
        (rgb[0], rgb[1], rgb[2]),
        intensity,
        rng,
        inner,
        outer,
        (float(p[0]), float(p[1]), float(p[2])),
        (float(d[0]), float(d[1]), float(d[2])),
        str(light.get("name", f"light {index}")),
    )


# ------------------------------------------------------------------------------------ fits


def gltf_spot(x: F64, inner: float, outer: float) -> F64:
    """The extension's angular attenuation at cosine x."""
    co, ci = math.cos(outer), math.cos(inner)
    scale = 1.0 / max(1e-3, ci - co)
    t = np.clip((x - co) * scale, 0.0, 1.0)
    return t * t


def spot_fit(inner: float, outer: float) -> tuple[tuple[float, float, float], float]:
    """(a0, a1, a2) for max(0, a0 + a1 x + a2 x^2) fitted to the glTF cone, and the largest
    error over x in [0, 1] (the samples the fit was made on)."""
    co = math.cos(outer)
    width = max(math.cos(inner) - co, 1e-3)
    fit = _spot_fit(np.linspace(0.0, 1.0, 1001), inner, outer)
    if fit is None:
        # a cone narrower than the grid's step (outer near 0): samples dense across it too
        dense = np.linspace(max(co - width, 0.0), 1.0, 501)
        fit = _spot_fit(
            np.unique(np.concatenate([np.linspace(0.0, 1.0, 1001), dense])), inner, outer
        )
    assert fit is not None  # the dense samples put hundreds above every root tried
    return fit


def _spot_fit(
    xs: F64, inner: float, outer: float
) -> tuple[tuple[float, float, float], float] | None:
    want = gltf_spot(xs, inner, outer)
    co, ci = math.cos(outer), math.cos(inner)
    width = max(ci - co, 1e-3)
    best: tuple[tuple[float, float, float], float] | None = None
    for r in np.linspace(co - 0.5 * width, co + 0.9 * width, 141):
        part = xs >= r
        if part.sum() < 3:
            continue
        x = xs[part]
        # q = (x - r)(p + s x) = -r p + (p - r s) x + s x^2, linear in (p, s)
        basis = np.stack([x - r, (x - r) * x], axis=1)
        (p, s), *_ = np.linalg.lstsq(basis, want[part], rcond=None)
        a = (-r * p, p - r * s, s)
        got = np.maximum(0.0, a[0] + a[1] * xs + a[2] * xs * xs)
        err = float(np.abs(got - want).max())
        if best is None or err < best[1]:
            best = ((float(a[0]), float(a[1]), float(a[2])), err)
    return best


def gltf_distance(d: F64, scale: float, rng: float | None) -> F64:
    """The extension's distance falloff times `scale` (E x intensity), clamped to [0, 1]."""
    with np.errstate(divide="ignore"):
        att = scale / (d * d)
    if rng is not None:
        att = att * np.clip(1.0 - (d / rng) ** 4, 0.0, 1.0)
    return np.clip(att, 0.0, 1.0)


def distance_fit(scale: float, rng: float | None) -> tuple[tuple[float, float, float], float]:
    """(k0, k1, k2) for 1 / (k0 + k1 d + k2 d^2) against the glTF falloff times `scale`, and
    the largest error of the clamped attenuation over (0, range] (0 without a range)."""
    exact = (0.0, 0.0, 1.0 / scale)
    if rng is None:
        return exact, 0.0
    d = np.linspace(rng / 400, rng, 400)
    want = gltf_distance(d, scale, rng)

    def error(k1: float, k2: float) -> float:
        den = k1 * d + k2 * d * d
        got = np.clip(1.0 / np.maximum(den, 1e-300), 0.0, 1.0)
        return float(np.abs(got - want).max())

    best = (exact, error(0.0, exact[2]))
    for s2 in np.linspace(1.0, 4.0, 31):
        for s1 in np.linspace(0.0, 3.0, 31):
            k1, k2 = s1 / (scale / rng), s2 / scale
            e = error(k1, k2)
            if e < best[1]:
                best = ((0.0, k1, k2), e)
    return best


def _rgba(rgb: tuple[float, float, float], gain: float) -> tuple[int, int, int, int]:
    r, g, b = (round(255 * c * gain) for c in rgb)
    return (r, g, b, 255)


def to_gx(lights: tuple[FileLight, ...], centre: F64, warnings: list[str]) -> list[GxLight]:
    """The file's lights as GX lights (the first 8), by the rules of the module's note."""
    if len(lights) > MAX_GX_LIGHTS:
        warnings.append(
            f"the model has {len(lights)} lights; GX has {MAX_GX_LIGHTS}: the first "
            f"{MAX_GX_LIGHTS} are used"
        )
        lights = lights[:MAX_GX_LIGHTS]
    peak = 1.0
    for light in lights:
        if light.kind == "directional":
            peak = max(peak, light.intensity)
        else:
            dist2 = float(np.sum((np.array(light.position) - centre) ** 2))
            peak = max(peak, light.intensity / max(dist2, 1e-12))
    exposure = 1.0 / peak
    out: list[GxLight] = []
    for light in lights:
        if light.kind == "directional":
            gain = min(1.0, exposure * light.intensity)
            full = (1.0, 0.0, 0.0)
            out.append(
                GxLight("directional", _rgba(light.color, gain), None, light.direction, full, full)
            )
            continue
        colour = _rgba(light.color, 1.0)
        scale = max(exposure * light.intensity, 1e-6)  # k2 stays within the coefficient bound
        k, err = distance_fit(scale, light.range)
        a: tuple[float, float, float] = (1.0, 0.0, 0.0)
        if light.kind == "spot":
            a, spot_err = spot_fit(light.inner, light.outer)
            err = max(err, spot_err)
        if err > WARN_ERROR:
            warnings.append(
                f"light {light.name!r}: its GX fit differs from glTF's falloff by up to "
                f"{err:.3f} of full scale"
            )
        out.append(GxLight(light.kind, colour, light.position, light.direction, a, k))
    return out
