"""`toonlit bench stability`: hard cases against an exact evaluation, class by class.

For each class of hard case (ties, near-degenerate vectors, lights at vertices, thresholds,
ill-conditioned coefficients, extreme coordinates) a fixed, seeded set of scenes is lit by the
reference tier (CPU, float64) and the hardware tier (GPU, float32, captured per vertex), and
each per-vertex output is compared with an evaluation of semantics.md sections 3-5 in 60-digit
decimal arithmetic (`decimal`; exact for the sums and products, the square roots to 60 digits)
from the same eye-space inputs. The table gives the scenes and components tried, each tier's
largest difference from that evaluation, and the share of components beyond section 10's bound
(reference: any difference; hardware: more than one step of S8). Section 10 exempts inputs
within float32 resolution of a threshold and ill-conditioned ones from the hardware bound: the
classes that aim at them show what float32 does there, which the bound does not promise.
"""

from __future__ import annotations

import decimal
import os
import platform
import random
from decimal import Decimal
from typing import Any

import numpy as np

from renderer import gx
from renderer.gl.context import renderer_name
from schemas.boundary import to_render_scene
from schemas.parse import SceneInvalid, parse_scene

decimal.getcontext().prec = 60
D0, HALF = Decimal(0), Decimal("0.5")


def _d(x: float) -> Decimal:
    return Decimal(float(x))  # the float's exact value


def _norm(v: list[Decimal]) -> Decimal:
    return sum((x * x for x in v), D0).sqrt()


def oracle_channel(scene: Any, c: int, pos: np.ndarray, nor: np.ndarray) -> list[list[int]]:
    """Channel c's 8-bit output at every vertex, by sections 3-5 in decimal arithmetic, from
    the scene's eye-space registers and the eye-space vertex positions and normals."""
    ch = scene.channels[c]
    pair = c // 2
    comps = [3] if c % 2 else [0, 1, 2]
    n_vert = pos.shape[0]
    colours = scene.mesh.colors0 if pair == 0 or scene.mesh.colors1 is None else scene.mesh.colors1
    out: list[list[int]] = []
    for v in range(n_vert):

        def reg(kind: str, register: tuple[int, ...], _v: int = v) -> list[int]:
            if kind == "vertex" and colours is not None:
                return [int(colours[_v][k]) for k in comps]
            if kind == "vertex":
                return [255 for _ in comps]
            return [register[k] for k in comps]

        M = reg(ch.material_source, scene.material[pair])
        if not ch.lighting:
            out.append(M)
            continue
        A = reg(ch.ambient_source, scene.ambient[pair])
        p = [_d(x) for x in pos[v]]
        raw_n = [_d(x) for x in nor[v]]
        nn = _norm(raw_n)
        N = [D0, D0, D0] if nn < Decimal("1e-12") else [x / nn for x in raw_n]
        T = [D0 for _ in comps]
        for i in ch.lights:
            light = scene.lights[i]
            lraw = [_d(light.position[k]) - p[k] for k in range(3)]
            sq = sum((x * x for x in lraw), D0)
            if sq < Decimal("1e-24"):
                L, d = N, D0
            else:
                d = sq.sqrt()
                L = [x / d for x in lraw]
            NL = sum((N[k] * L[k] for k in range(3)), D0)
            dif = {"none": Decimal(1), "signed": NL, "clamp": max(NL, D0)}[ch.diffuse]
            a = [_d(x) for x in light.a]
            kk = [_d(x) for x in light.k]
            Dv = [_d(x) for x in light.direction]
            if ch.attenuation == "none":
                att = Decimal(1)
            else:
                if ch.attenuation == "spot":
                    x = max(sum((L[k] * Dv[k] for k in range(3)), D0), D0)
                    den = kk[0] + kk[1] * d + kk[2] * d * d
                else:
                    x = max(sum((N[k] * Dv[k] for k in range(3)), D0), D0) if NL > 0 else D0
                    den = kk[0] + kk[1] * x + kk[2] * x * x
                num = max(a[0] + a[1] * x + a[2] * x * x, D0)
                tiny = abs(den) < Decimal("1e-20")  # section 4's zero division
                att = (Decimal(1) if num > 0 else D0) if tiny else num / den
            for j, k in enumerate(comps):
                T[j] += att * dif * light.color[k]
        row = []
        for j in range(len(comps)):
            t = min(max(T[j], Decimal(-255)), Decimal(255))
            s8 = int((t + HALF).to_integral_value(rounding=decimal.ROUND_FLOOR))
            lq = min(max(A[j] + s8, 0), 255)
            row.append((M[j] * (lq + (lq >> 7))) >> 8)  # the console's multiply
        out.append(row)
    return out


# ---------------------------------------------------------------------------- the classes


def _base(
    rng: random.Random, positions: list[list[float]], normals: list[list[float]]
) -> dict[str, Any]:
    return {
        "mesh": {"arrays": {"positions": positions, "normals": normals}},
        "camera": {"eye": [0.0, 0.0, 0.0], "target": [0.0, 0.0, -1.0], "near": 0.01, "far": 1e7},
        "registers": {
            "material0": [rng.randrange(256) for _ in range(3)] + [255],
            "ambient0": [rng.randrange(200) for _ in range(3)] + [255],
        },
        "channels": {"color0": {"lighting": True, "diffuse": "clamp", "attenuation": "spot"}},
    }


def _tri(rng: random.Random, centre: list[float], scale: float = 1.0) -> list[list[float]]:
    return [[c + scale * rng.uniform(-1, 1) for c in centre] for _ in range(3)]


def ties(rng: random.Random) -> dict[str, Any]:
    att = rng.choice([0.75, 0.25, 0.375, 0.625, 0.5])
    doc = _base(rng, _tri(rng, [0.0, 0.0, -3.0]), [[0.0, 0.0, 1.0]] * 3)
    doc["lights"] = [
        {"kind": "point", "space": "view", "position": [0.0, 0.0, 2.0 + k], "a": [att, 0.0, 0.0],
         "k": [1.0, 0.0, 0.0], "color": [2 * rng.randrange(128) + 1, rng.randrange(256), 0, 255]}
        for k in range(rng.randint(1, 3))
    ]  # fmt: skip
    doc["channels"]["color0"]["diffuse"] = "none"
    return doc


def near_degenerate(rng: random.Random) -> dict[str, Any]:
    scale = 10.0 ** rng.choice([-200, -150, -13, 150, 200, 300])
    normals = [[scale * rng.uniform(-1, 1) for _ in range(3)] for _ in range(3)]
    doc = _base(rng, _tri(rng, [0.0, 0.0, -3.0]), normals)
    direction = [10.0 ** rng.choice([-5, 0, 100, 150]) * rng.uniform(-1, 1) for _ in range(3)]
    doc["lights"] = [
        {
            "kind": "directional",
            "space": "view",
            "direction": direction,
            "color": [255, 200, 100, 255],
        }
    ]
    return doc


def lights_at_vertices(rng: random.Random) -> dict[str, Any]:
    positions = _tri(rng, [0.0, 0.0, -3.0])
    at = positions[0]
    offset = rng.choice([0.0, 1e-13, 1e-9, 1e-7])
    doc = _base(rng, positions, [[rng.uniform(-1, 1) for _ in range(3)] for _ in range(3)])
    doc["lights"] = [{"kind": "spot", "space": "view", "position": [at[0] + offset, at[1], at[2]],
                      "direction": [0.0, 0.0, -1.0], "color": [255, 255, 255, 255],
                      "distance": {"fn": "medium", "ref_distance": 1.0, "ref_brightness": 0.5}}]  # fmt: skip
    return doc


def thresholds(rng: random.Random) -> dict[str, Any]:
    # a sum a hair either side of an integer and a half
    c = rng.randrange(1, 256)
    target = rng.randrange(0, c) + 0.5 + rng.choice([-1e-9, -1e-12, 1e-12, 1e-9])
    doc = ties(rng)
    doc["lights"] = [{"kind": "point", "space": "view", "position": [0.0, 0.0, 2.0],
                      "a": [target / c, 0.0, 0.0], "k": [1.0, 0.0, 0.0], "color": [c, c, c, 255]}]  # fmt: skip
    return doc


def ill_conditioned(rng: random.Random) -> dict[str, Any]:
    doc = _base(rng, _tri(rng, [0.0, 0.0, -3.0]), [[0.0, 0.0, 1.0]] * 3)
    big = 10.0 ** rng.uniform(4, 6)
    doc["lights"] = [{"kind": "spot", "space": "view", "position": [0.0, 0.0, 1.0], "direction": [0.0, 0.0, -1.0],
                      "a": [big, -big, rng.uniform(-1, 1)], "k": [big, -big * rng.uniform(0.2, 0.3), 1.0],
                      "color": [255, 255, 255, 255]}]  # fmt: skip
    return doc


def extreme_coordinates(rng: random.Random) -> dict[str, Any]:
    far = 10.0 ** rng.uniform(4.5, 5.9)
    doc = _base(
        rng,
        _tri(rng, [far, -far, -far], far * 1e-3),
        [[rng.uniform(-1, 1) for _ in range(3)] for _ in range(3)],
    )
    doc["lights"] = [{"kind": "point", "space": "view", "position": [far * 0.99, -far, -far * 1.01],
                      "color": [255, 180, 90, 255],
                      "distance": {"fn": "steep", "ref_distance": far * 0.01, "ref_brightness": 0.5}}]  # fmt: skip
    return doc


CLASSES = {
    "ties": ties,
    "near-degenerate vectors": near_degenerate,
    "lights at vertices": lights_at_vertices,
    "thresholds": thresholds,
    "ill-conditioned coefficients": ill_conditioned,
    "extreme coordinates": extreme_coordinates,
}


def run(repeat: int) -> dict[str, Any]:
    """`repeat` scenes a class (seeded: the same scenes every run)."""
    from renderer.gl import GLRenderer

    gl = GLRenderer()
    rows = []
    try:
        for name, make in CLASSES.items():
            rng = random.Random(f"toonlit-stability-{name}")
            tried = comps = 0
            worst = {"reference": 0, "hardware": 0}
            beyond = {"reference": 0, "hardware": 0}
            nonfinite = 0
            for _ in range(repeat):
                doc = make(rng)
                try:
                    base = parse_scene(doc)
                except SceneInvalid:  # a scene the schema refuses is not tried
                    continue
                tried += 1
                # the camera sits at the origin looking down -z: world is eye space, and the
                # exact evaluation starts from the document's own numbers
                arrays = doc["mesh"]["arrays"]
                pos = np.array(arrays["positions"], dtype=np.float64)
                nor = np.array(arrays["normals"], dtype=np.float64)
                ref = to_render_scene(base.model_copy(update={"accuracy": "reference"}))
                assert np.array_equal(ref.camera.view, np.eye(4))
                exact = np.array(oracle_channel(ref, 0, pos, nor), dtype=np.int64)
                M = np.array(ref.material[0][:3], dtype=np.int64)[None, :]
                diff = np.abs(gx.evaluate(ref).channels["color0"].out.astype(np.int64) - exact)
                worst["reference"] = max(worst["reference"], int(diff.max()))
                beyond["reference"] += int((diff > 0).sum())
                comps += diff.size
                hw = to_render_scene(base.model_copy(update={"accuracy": "hardware"}))
                frame = gl.render(hw, images=())
                assert frame.vertices is not None
                raw = frame.vertices.channels["color0"].out
                if not np.isfinite(raw).all():
                    nonfinite += 1
                    continue
                diff = np.abs(raw.astype(np.int64) - exact)
                worst["hardware"] = max(worst["hardware"], int(diff.max()))
                # one step of S8: 1 in the output, 2 only at Lq 127 <-> 128 for odd M >= 129
                # (section 10)
                two_ok = (diff == 2) & (M % 2 == 1) & (M >= 129)
                beyond["hardware"] += int(((diff > 1) & ~two_ok).sum())
            rows.append(
                {
                    "class": name,
                    "scenes": tried,
                    "components": comps,
                    "max_diff": worst,
                    "beyond_bound": {t: (beyond[t] / comps if comps else 0.0) for t in beyond},
                    "hardware_nonfinite": nonfinite,
                }
            )
        renderer = renderer_name(gl.ctx)
    finally:
        gl.release()
    return {
        "benchmark": "stability",
        "machine": f"{platform.machine()}, {len(os.sched_getaffinity(0))} CPUs",
        "gl_renderer": renderer,
        "scenes_per_class": repeat,
        "rows": rows,
    }


def markdown(r: dict[str, Any]) -> str:
    lines = [
        f"Machine: {r['machine']}; GL renderer: {r['gl_renderer'] or '(see toonlit serve /readyz)'}; "
        f"{r['scenes_per_class']} seeded scenes a class, COLOR0 at every vertex, against a "
        "60-digit decimal evaluation of semantics.md sections 3-5.",
        "",
        "| class | scenes | components | reference: largest difference | reference: beyond the bound | hardware: largest difference | hardware: beyond one step |",
        "|---|--:|--:|--:|--:|--:|--:|",
    ]
    for row in r["rows"]:
        lines.append(
            f"| {row['class']} | {row['scenes']} | {row['components']} | {row['max_diff']['reference']} "
            f"| {100 * row['beyond_bound']['reference']:.2f}% | {row['max_diff']['hardware']} "
            f"| {100 * row['beyond_bound']['hardware']:.2f}% |"
        )
    return "\n".join(lines)


def format_report(r: dict[str, Any]) -> str:
    return "toonlit bench stability\n" + markdown(r)


__all__ = ["CLASSES", "format_report", "markdown", "oracle_channel", "run"]
