"""Ramps by stops: an artist's gradient becomes texture rows that switch where the stops say.

A ramp is `size` texels wide and one row high. Each texel takes the ramp's colour at the point
of s that the texture's lookup rule (semantics.md section 7) maps onto that texel's centre:

* texel rule `seed`, nearest: `i = floor(s*W + 0.5)`, so texel i serves s in
  [(i - 0.5)/W, (i + 0.5)/W) and takes the colour at s = i/W (the end texels serve what is
  left of [0, 1]: texel 0 [0, 0.5/W), texel W-1 [(W - 1.5)/W, 1], and take their middles);
* texel rule `gl`, nearest (`i = floor(s*W)`), and linear under either rule (which blends
  texels i and i+1 about u = i + 0.5): texel i takes the colour at s = (i + 0.5)/W.

A constant ramp's band then switches within half a texel of its stop under the nearest rules,
and its one-texel blend is centred within half a texel of it under linear, so a two-stop ramp
splits at 0.5 whichever rule the texture has (the seed rule alone would move a hand-made
2-texel ramp's switch to s = 0.25). The rows made replace the ramp in the validated scene, so
`scene.json` shows them.
"""

from __future__ import annotations

import itertools
import math
from typing import Annotated, Literal

from pydantic import Field

from schemas.base import MAX_TEXTURE_SIZE, RGBA8, Model


class Stop(Model):
    at: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]
    color: RGBA8
    soft: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)] = Field(
        default=0.0,
        description="constant ramps: the width of brightness over which this stop's edge blends "
        "from the band below, centred on `at` (at most half of each band beside it); 0: a "
        "hard edge",
    )


class Ramp(Model):
    """Stops in any order (a stop listed later wins a tie); below the first stop the first
    colour holds, from the last the last. `constant`: each stop's colour holds until the next;
    `linear`: colours blend between neighbouring stops, rounded to 8 bits."""

    stops: Annotated[list[Stop], Field(min_length=1, max_length=MAX_TEXTURE_SIZE)]
    interpolation: Literal["constant", "linear"] = "constant"
    size: Annotated[int, Field(ge=1, le=MAX_TEXTURE_SIZE)] = 256


def texel_centre(i: int, width: int, texel_rule: str, filter: str) -> float:
    """The middle of the s in [0, 1] that the lookup maps onto texel i (the module's note)."""
    if texel_rule == "seed" and filter == "nearest":
        # rounding gives the end texels half a texel inside [0, 1] and clamping half more
        # to the last: texel 0 serves [0, 0.5/W), texel W-1 [(W - 1.5)/W, 1]
        lo = max((i - 0.5) / width, 0.0)
        hi = 1.0 if i == width - 1 else (i + 0.5) / width
        return (lo + hi) / 2
    return (i + 0.5) / width


def colour_at(ramp: Ramp, s: float) -> list[int]:
    stops = sorted(ramp.stops, key=lambda st: st.at)  # stable: a later stop wins a tie
    if s < stops[0].at:
        return list(stops[0].color)
    if ramp.interpolation == "constant":
        return list([st for st in stops if st.at <= s][-1].color)
    for lo, hi in itertools.pairwise(stops):
        if lo.at <= s < hi.at:
            f = (s - lo.at) / (hi.at - lo.at)
            return [
                math.floor(a + (b - a) * f + 0.5) for a, b in zip(lo.color, hi.color, strict=True)
            ]
    return list(stops[-1].color)


def without_soft_edges(ramp: Ramp) -> Ramp:
    """A constant ramp with soft edges as the linear ramp it stands for: each band flat, and
    each soft edge a blend from the band below to its own over `soft`, centred on its stop
    (clamped to half of each band beside it); a hard edge is two stops at one point, which
    switches exactly where the constant ramp does. Other ramps as they are."""
    if ramp.interpolation != "constant" or not any(st.soft > 0 for st in ramp.stops):
        return ramp
    stops = sorted(ramp.stops, key=lambda st: st.at)  # stable: a later stop wins a tie
    out = [Stop(at=stops[0].at, color=stops[0].color)]
    for k in range(1, len(stops)):
        a = stops[k].at
        below = a - stops[k - 1].at
        above = (stops[k + 1].at if k + 1 < len(stops) else 1.0) - a
        half = min(stops[k].soft / 2, below / 2, above / 2)
        out.append(Stop(at=max(a - half, 0.0), color=stops[k - 1].color))
        out.append(Stop(at=min(a + half, 1.0), color=stops[k].color))
    return Ramp(stops=out, interpolation="linear", size=ramp.size)


def ramp_rows(ramp: Ramp, texel_rule: str, filter: str) -> list[list[list[int]]]:
    """The ramp as one row of `size` RGBA8 texels."""
    w = ramp.size
    plain = without_soft_edges(ramp)
    return [[colour_at(plain, texel_centre(i, w, texel_rule, filter)) for i in range(w)]]
