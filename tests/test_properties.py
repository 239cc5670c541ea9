"""Property tests over random valid scenes: outputs finite and in range; fast and hardware agree
to within the quantisation."""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from renderer import gx
from schemas.boundary import to_render_scene
from schemas.parse import parse_scene

coord = st.floats(-5, 5, allow_nan=False, allow_infinity=False)
vec3 = st.lists(coord, min_size=3, max_size=3)
nonzero3 = vec3.filter(lambda v: sum(x * x for x in v) > 1e-6)
byte = st.integers(0, 255)
rgba = st.lists(byte, min_size=4, max_size=4)


@st.composite
def lights(draw: st.DrawFn) -> dict[str, Any]:
    kind = draw(st.sampled_from(["point", "spot", "directional", "specular"]))
    light: dict[str, Any] = {
        "kind": kind,
        "color": draw(rgba),
        "space": draw(st.sampled_from(["world", "view"])),
    }
    if kind in ("point", "spot"):
        light["position"] = draw(vec3)
    if kind != "point":
        light["direction"] = draw(nonzero3)
    light["spot"] = {
        "cutoff": draw(st.floats(10, 90)),
        "fn": draw(st.sampled_from(["off", "flat", "cos", "cos2", "sharp", "ring1", "ring2"])),
    }
    light["distance"] = {
        "ref_distance": draw(st.floats(0.1, 10)),
        "ref_brightness": draw(st.floats(0.05, 0.95)),
        "fn": draw(st.sampled_from(["off", "gentle", "medium", "steep"])),
    }
    light["shininess"] = draw(st.floats(0, 64))
    if draw(st.booleans()):
        light["k"] = draw(st.lists(st.floats(-3, 3), min_size=3, max_size=3))
    return light


@st.composite
def scenes(draw: st.DrawFn) -> dict[str, Any]:
    n = 3 * draw(st.integers(1, 6))
    positions = draw(st.lists(vec3, min_size=n, max_size=n))
    normals = draw(st.lists(st.one_of(vec3, st.just([0.0, 0.0, 0.0])), min_size=n, max_size=n))
    colors = draw(st.lists(rgba, min_size=n, max_size=n))
    ls = draw(st.lists(lights(), min_size=1, max_size=8))
    channel = st.fixed_dictionaries(
        {
            "lighting": st.booleans(),
            "material_source": st.sampled_from(["register", "vertex"]),
            "ambient_source": st.sampled_from(["register", "vertex"]),
            "lights": st.lists(st.integers(0, len(ls) - 1), unique=True, max_size=len(ls)),
            "diffuse": st.sampled_from(["none", "signed", "clamp"]),
            "attenuation": st.sampled_from(["none", "spot", "specular"]),
        }
    )
    width = draw(st.integers(1, 16))
    texture = {
        "rows": [[draw(rgba)] * width] * draw(st.integers(1, 4)),
        "filter": draw(st.sampled_from(["nearest", "linear"])),
        "wrap": draw(st.sampled_from(["clamp", "repeat", "mirror"])),
        "texel_rule": draw(st.sampled_from(["seed", "gl"])),
    }
    return {
        "mesh": {"arrays": {"positions": positions, "normals": normals, "colors": colors}},
        "camera": {"eye": [0.0, 0.0, 12.0]},
        "lights": ls,
        "channels": {name: draw(channel) for name in ("color0", "alpha0", "color1", "alpha1")},
        "registers": {f"{r}{p}": draw(rgba) for r in ("material", "ambient") for p in (0, 1)},
        "texgens": [{"source": draw(st.sampled_from(["color0", "color1"]))}],
        "textures": [texture],
    }


def _run(doc: dict[str, Any], accuracy: str) -> gx.VertexResult:
    return gx.evaluate(to_render_scene(parse_scene({**doc, "accuracy": accuracy})), detail=True)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenes())
def test_outputs_finite_in_range_and_tiers_agree(doc: dict[str, Any]) -> None:
    hw = _run(doc, "hardware")
    fast = _run(doc, "fast")
    for name in ("color0", "alpha0", "color1", "alpha1"):
        h, f = hw.channels[name].out, fast.channels[name].out
        assert np.isfinite(h).all() and np.isfinite(f).all()
        assert (h == np.round(h)).all() and h.min() >= 0 and h.max() <= 255
        assert f.min() >= 0.0 and f.max() <= 1.0
        # quantisation: S rounds by at most 0.5 in 8 bits, the hardware multiply departs from
        # M*L/255 by at most 1.43 (exhaustive over 256 x 256): below 2 in all
        assert np.abs(f * 255.0 - h).max() < 2.0
        s = hw.channels[name].sum
        if s is not None:
            assert np.isfinite(s).all()
        for att, dif in hw.channels[name].lights.values():
            assert np.isfinite(att).all() and np.isfinite(dif).all()
    for a, b in zip(hw.texcoords, fast.texcoords, strict=True):
        assert a.min() >= 0.0 and a.max() <= 1.0 and b.min() >= 0.0 and b.max() <= 1.0
        assert np.abs(a - b).max() < 2.0 / 255.0
    for texels in hw.texels.values():
        assert texels.min() >= 0


@settings(max_examples=40, deadline=None)
@given(scenes())
def test_reference_equals_hardware_on_the_cpu(doc: dict[str, Any]) -> None:
    # hardware and reference differ only in where they run (GPU float32 vs CPU float64): the
    # CPU evaluation of both is the same integer pipeline
    a, b = _run(doc, "hardware"), _run(doc, "reference")
    for name in ("color0", "alpha0", "color1", "alpha1"):
        assert (a.channels[name].out == b.channels[name].out).all()


@settings(max_examples=60, deadline=None)
@given(scenes())
def test_evaluation_is_deterministic(doc: dict[str, Any]) -> None:
    from renderer.gx.evaluate import dump

    scene = to_render_scene(parse_scene(doc))
    assert dump(gx.evaluate(scene, detail=True), detail=True) == dump(
        gx.evaluate(scene, detail=True), detail=True
    )


def _numbers(value: Any) -> int:
    if isinstance(value, list):
        return sum(_numbers(v) for v in value)
    if isinstance(value, dict):
        return sum(_numbers(v) for v in value.values())
    return 1


@settings(max_examples=60, deadline=None)
@given(scenes(), st.booleans(), st.integers(0, 2))
def test_dump_values_counts_every_number_of_the_dump(
    doc: dict[str, Any], detail: bool, extra_texgens: int
) -> None:
    """The service refuses a dump by this count before building it, so it must be exact."""
    from renderer.gx.evaluate import dump, dump_values

    doc = {**doc, "texgens": doc["texgens"] + [{"source": "uv0"}] * extra_texgens}
    scene = to_render_scene(parse_scene(doc))
    out = dump(gx.evaluate(scene, detail=detail), detail=detail)
    counted = _numbers({k: v for k, v in out.items() if k not in ("count", "texel_texgens")})
    assert dump_values(scene, detail=detail) == counted
