"""Per-vertex lighting: attenuation and diffuse factors (semantics.md section 4) and the channel
equation (section 3). Work is done only for the lights in a channel's mask; the geometry of a
light (L, d, N.L) is computed once and shared by every channel that uses the light."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from renderer.scene import Channel, Light

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

ZERO_LENGTH_SQ = 1e-24  # semantics.md section 4: |v|^2 below this is a zero vector
ZERO_DENOMINATOR = 1e-20  # semantics.md section 4: |denominator| below this is a zero division

# a shadowed light's shadow term at eye-space points from their positions and N.L (cast
# shadows, an extension: renderer/gl/shadows.py), multiplying the light's diffuse term
ShadowTerm = Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]


@dataclass
class LightGeometry:
    """L, d and N.L of one light at every vertex."""

    L: F64
    d: F64
    NL: F64


def light_geometry(position: F64, normal: F64, light: Light) -> LightGeometry:
    lraw = np.asarray(light.position, dtype=np.float64)[None, :] - position
    sq = np.einsum("ij,ij->i", lraw, lraw)
    on_light = sq < ZERO_LENGTH_SQ
    d = np.sqrt(sq)
    with np.errstate(divide="ignore", invalid="ignore"):
        L = lraw / d[:, None]
    if on_light.any():
        # The vertex is on the light: use the normal (the intended fallback; Dolphin's version
        # never fires because normalising 0 gives NaN, gx_semantics.md section 4).
        L[on_light] = normal[on_light]
        d[on_light] = 0.0
    NL = np.einsum("ij,ij->i", normal, L)
    return LightGeometry(L, d, NL)


def _safe_divide(num: F64, den: F64) -> F64:
    tiny = np.abs(den) < ZERO_DENOMINATOR
    # divide only where the denominator is usable: |num| <= 3e6 and |den| >= 1e-20 keep the
    # quotient finite (semantics.md section 9 bounds)
    att = np.divide(num, den, out=np.zeros_like(num), where=~tiny)
    att[tiny] = np.where(num[tiny] > 0, 1.0, 0.0)
    return att


def diffuse_factor(geom: LightGeometry, fn: str) -> F64:
    if fn == "none":
        return np.ones_like(geom.NL)
    if fn == "signed":
        return geom.NL
    return np.maximum(geom.NL, 0.0)


def attenuation_factor(geom: LightGeometry, normal: F64, light: Light, fn: str) -> F64:
    if fn == "none":
        return np.ones_like(geom.NL)
    a0, a1, a2 = light.a
    k0, k1, k2 = light.k
    D = np.asarray(light.direction, dtype=np.float64)
    if fn == "spot":
        x = np.maximum(geom.L @ D, 0.0)
        den = k0 + k1 * geom.d + k2 * geom.d * geom.d
    else:  # specular: the same quadratic in x above and below; distance is not used
        x = np.where(geom.NL > 0.0, np.maximum(normal @ D, 0.0), 0.0)
        den = k0 + k1 * x + k2 * x * x
    num = np.maximum(a0 + a1 * x + a2 * x * x, 0.0)
    return _safe_divide(num, den)


@dataclass
class LightCache:
    """Factors shared between channels within one evaluation."""

    position: F64
    normal: F64
    lights: tuple[Light, ...]
    shadows: Mapping[int, ShadowTerm] = field(default_factory=dict)
    geometry: dict[int, LightGeometry] = field(default_factory=dict)
    diffuse: dict[tuple[int, str], F64] = field(default_factory=dict)
    attenuation: dict[tuple[int, str], F64] = field(default_factory=dict)

    def geom(self, i: int) -> LightGeometry:
        g = self.geometry.get(i)
        if g is None:
            g = self.geometry[i] = light_geometry(self.position, self.normal, self.lights[i])
        return g

    def factors(self, i: int, diffuse: str, attenuation: str) -> tuple[F64, F64]:
        kd, ka = (i, diffuse), (i, attenuation)
        if kd not in self.diffuse:
            dif = diffuse_factor(self.geom(i), diffuse)
            shadow = self.shadows.get(i)
            if shadow is not None:
                dif = dif * shadow(self.position, self.geom(i).NL)
            self.diffuse[kd] = dif
        if ka not in self.attenuation:
            self.attenuation[ka] = attenuation_factor(
                self.geom(i), self.normal, self.lights[i], attenuation
            )
        return self.attenuation[ka], self.diffuse[kd]


@dataclass
class ChannelResult:
    out: F64  # (N, c): integers 0-255 in hardware/reference, floats 0-1 in fast
    sum: F64 | None = None  # (N, c): S before the [-1, 1] clamp; None when lighting is off
    lights: dict[int, tuple[F64, F64]] = field(default_factory=dict)  # i -> (attenuation, diffuse)


def hardware_multiply(M: I64, L: I64) -> I64:
    """The console's M*L/255: (M * (L + (L >> 7))) >> 8, exact on hardware for every pair
    (dolphin-emu/hwtests gxtest/lighting.cpp; gx_semantics.md section 2)."""
    return (M * (L + (L >> 7))) >> 8


def evaluate_channel(
    channel: Channel,
    components: slice,
    material: F64,
    ambient: F64,
    cache: LightCache,
    fast: bool,
) -> ChannelResult:
    """One channel at every vertex. `material` and `ambient` are (N, c) 8-bit values."""
    if not channel.lighting:
        # The material passes through untouched (seed [0075]); one copy, nothing else.
        return ChannelResult(material / 255.0 if fast else material.copy())
    used: dict[int, tuple[F64, F64]] = {}
    if fast:
        total = np.zeros_like(material)
        for i in channel.lights:  # ascending
            att, dif = cache.factors(i, channel.diffuse, channel.attenuation)
            colour = np.asarray(cache.lights[i].color[components], dtype=np.float64) / 255.0
            total += (att * dif)[:, None] * colour[None, :]
            used[i] = (att, dif)
        S = np.clip(total, -1.0, 1.0)  # seed [0076]: the light sum is clamped to [-1, 1]
        out = material / 255.0 * np.clip(ambient / 255.0 + S, 0.0, 1.0)
        return ChannelResult(out, total, used)
    # semantics.md section 3: T in units of 1/255, never divided before S8, so that a sum that
    # is exactly an integer and a half (att 0.75 x colour 22 = 16.5) rounds up as the formula
    # says; dividing by 255 first lands such ties just below the half in float64
    T = np.zeros_like(material)
    for i in channel.lights:  # ascending
        att, dif = cache.factors(i, channel.diffuse, channel.attenuation)
        colour = np.asarray(cache.lights[i].color[components], dtype=np.float64)
        T += (att * dif)[:, None] * colour[None, :]
        used[i] = (att, dif)
    S8 = np.floor(np.clip(T, -255.0, 255.0) + 0.5).astype(np.int64)
    Lq = np.clip(ambient.astype(np.int64) + S8, 0, 255)
    out = hardware_multiply(material.astype(np.int64), Lq).astype(np.float64)
    return ChannelResult(out, T / 255.0, used)
