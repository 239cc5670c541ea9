"""The per-vertex pipeline of semantics.md sections 2-7 over a whole mesh, and the dump of
`spec/api.md`."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.gx.lighting import ChannelResult, LightCache, ShadowTerm, evaluate_channel
from renderer.gx.sampling import selected_texel, texcoords
from renderer.mesh import normalize_rows
from renderer.scene import CHANNELS, Scene, sampled_texgens

F64 = NDArray[np.float64]
WHITE = np.array([255, 255, 255, 255], dtype=np.uint8)


@dataclass
class VertexResult:
    position_eye: F64  # (N, 3)
    normal_eye: F64  # (N, 3), unit or zero
    channels: dict[str, ChannelResult]  # color*: (N, 3), alpha*: (N, 1)
    texcoords: list[F64] = field(default_factory=list)  # per texgen, (N, 2)
    texels: dict[int, NDArray[np.int64]] = field(default_factory=dict)  # texgen -> (N, 2)
    fast: bool = False

    def pair(self, p: int) -> F64:
        """Pair p as RGBA (N, 4): 8-bit values, or floats in fast accuracy."""
        return np.concatenate(
            [self.channels[f"color{p}"].out, self.channels[f"alpha{p}"].out], axis=1
        )


def eye_space(scene: Scene) -> tuple[F64, F64]:
    view = scene.camera.view
    pos = scene.mesh.positions @ view[:3, :3].T + view[:3, 3]
    normal_matrix = np.linalg.inv(view[:3, :3]).T
    nor = normalize_rows(scene.mesh.normals @ normal_matrix.T)
    return pos, nor


def vertex_colours(scene: Scene) -> tuple[F64, F64]:
    """Pair 0 reads COLOR_0; pair 1 reads COLOR_1 if present, else COLOR_0; absent: opaque
    white (semantics.md section 2)."""
    n = scene.mesh.vertex_count
    c0 = scene.mesh.colors0
    c1 = scene.mesh.colors1 if scene.mesh.colors1 is not None else c0
    white = np.broadcast_to(WHITE, (n, 4))
    return (
        (c0 if c0 is not None else white).astype(np.float64),
        (c1 if c1 is not None else white).astype(np.float64),
    )


def _source(
    kind: str, vertex: F64, register: tuple[int, int, int, int], comps: slice, n: int
) -> F64:
    """A channel's material or ambient: the vertex colour or the register, (N, c)."""
    if kind == "vertex":
        return vertex[:, comps]
    width = comps.stop - comps.start
    return np.broadcast_to(np.asarray(register[comps], dtype=np.float64), (n, width))


def evaluate(scene: Scene, *, detail: bool = False) -> VertexResult:
    """Sections 2-7 at every vertex of the scene's mesh."""
    pos, nor = eye_space(scene)
    uv = (scene.mesh.uv0, scene.mesh.uv1)
    result = evaluate_points(scene, pos, nor, vertex_colours(scene), uv, detail=detail)
    if scene.batches:
        result.texels = sampled_texels(scene, result.texcoords, scene.accuracy == "fast")
    return result


def sampled_texels(
    scene: Scene, coords: list[NDArray[np.float64]], fast: bool
) -> dict[int, NDArray[np.int64]]:
    """The texel each vertex selects in every sampled texture (semantics.md section 7), from
    its batch's texture where material slots give batches their own images."""
    out: dict[int, NDArray[np.int64]] = {}
    for tg, tex in sampled_texgens(scene).items():
        st = coords[tg]
        if not any(b.textures[tex] is not scene.textures[tex] for b in scene.batches):
            out[tg] = selected_texel(scene.textures[tex], st, fast)
            continue
        sel = np.zeros((st.shape[0], 2), dtype=np.int64)
        outside = np.ones(st.shape[0], dtype=bool)  # points and lines belong to no batch
        for b in scene.batches:
            rows = slice(b.first_vertex, b.first_vertex + b.vertex_count)
            sel[rows] = selected_texel(b.textures[tex], st[rows], fast)
            outside[rows] = False
        if outside.any():
            sel[outside] = selected_texel(scene.textures[tex], st[outside], fast)
        out[tg] = sel
    return out


def evaluate_points(
    scene: Scene,
    pos: F64,
    nor: F64,
    vcol: tuple[F64, F64],
    uv: tuple[F64 | None, F64 | None],
    *,
    detail: bool = False,
    shadows: Mapping[int, ShadowTerm] | None = None,
) -> VertexResult:
    """Sections 3-7 at given eye-space points: mesh vertices, or fragments for the reference
    tier's pixel lighting rate. Normals must be unit or zero; vertex colours 8-bit values.
    `shadows`: each shadowed light's shadow term (renderer/gl/shadows.py)."""
    fast = scene.accuracy == "fast"
    cache = LightCache(pos, nor, scene.lights, shadows or {})
    n = pos.shape[0]
    results: dict[str, ChannelResult] = {}
    for c, name in enumerate(CHANNELS):
        pair, is_alpha = c // 2, c % 2 == 1
        comps = slice(3, 4) if is_alpha else slice(0, 3)
        ch = scene.channels[c]

        material = _source(ch.material_source, vcol[pair], scene.material[pair], comps, n)
        ambient = (
            _source(ch.ambient_source, vcol[pair], scene.ambient[pair], comps, n)
            if ch.lighting
            else material
        )
        res = evaluate_channel(ch, comps, np.asarray(material), np.asarray(ambient), cache, fast)
        if not detail:
            res.lights = {}
        results[name] = res
    result = VertexResult(pos, nor, results, fast=fast)
    pairs = (result.pair(0), result.pair(1))
    result.texcoords = [texcoords(tg, pairs, uv, fast, nor) for tg in scene.texgens]
    for tg, tex in sampled_texgens(scene).items():
        result.texels[tg] = selected_texel(scene.textures[tex], result.texcoords[tg], fast)
    return result


def _rounded(arr: F64, digits: int = 9) -> F64:
    """Rounded, as float64 (orjson writes a float32 array's shortest float32 form, not the
    float64 one its list has) and C-contiguous (orjson writes no other)."""
    return np.ascontiguousarray(np.round(np.asarray(arr, dtype=np.float64), digits))


def _values(arr: F64, fast: bool, flat: bool) -> NDArray[Any]:
    data = arr[:, 0] if flat else arr
    if fast:
        return _rounded(data, 7)
    return np.ascontiguousarray(data, dtype=np.int64)


def dump_values(scene: Scene, *, detail: bool = False) -> int:
    """How many numbers `dump` writes for the scene, without evaluating it: per vertex 14 for
    position, normal and the four channels, 2 per texgen's coordinate and 2 per sampled texel,
    and with `detail`, per lit channel its sum (3 or 1) and 2 per light in its mask."""
    per_vertex = 14 + 2 * len(scene.texgens) + 2 * len(sampled_texgens(scene))
    if detail:
        for c, ch in enumerate(scene.channels):
            if ch.lighting:
                per_vertex += (1 if c % 2 else 3) + 2 * len(ch.lights)
    return scene.mesh.vertex_count * per_vertex


def dump_arrays(result: VertexResult, *, detail: bool = False) -> dict[str, Any]:
    """The per-vertex dump of `spec/api.md`, in glTF vertex order, with a C-contiguous numpy
    array where the JSON has a list of numbers: the service writes it with orjson's numpy
    support, the same bytes as from `dump`'s lists. A 164k-vertex dump took 0.56 s to make as
    lists and 16 ms as arrays."""
    fast = result.fast
    ch = result.channels
    out: dict[str, Any] = {
        "count": int(result.position_eye.shape[0]),
        "position_eye": _rounded(result.position_eye),
        "normal_eye": _rounded(result.normal_eye),
        "color0": _values(ch["color0"].out, fast, False),
        "alpha0": _values(ch["alpha0"].out, fast, True),
        "color1": _values(ch["color1"].out, fast, False),
        "alpha1": _values(ch["alpha1"].out, fast, True),
        "texcoords": [_rounded(st) for st in result.texcoords],
        "texels": [
            np.ascontiguousarray(result.texels[k], dtype=np.int64) for k in sorted(result.texels)
        ],
        # which texgen each list of `texels` belongs to (an addition to the api.md contract)
        "texel_texgens": sorted(result.texels),
    }
    if detail:
        det: dict[str, Any] = {}
        for name, res in ch.items():
            if res.sum is None:
                continue
            s = res.sum[:, 0] if name.startswith("alpha") else res.sum
            det[name] = {
                "sum": _rounded(s),
                "lights": {
                    str(i): {
                        "attenuation": _rounded(a),
                        "diffuse": _rounded(d),
                    }
                    for i, (a, d) in sorted(res.lights.items())
                },
            }
        out["detail"] = det
    return out


def dump(result: VertexResult, *, detail: bool = False) -> dict[str, Any]:
    """The per-vertex dump of `spec/api.md` in plain Python lists (what its JSON reads as)."""
    out: dict[str, Any] = _as_lists(dump_arrays(result, detail=detail))
    return out


def _as_lists(value: Any) -> Any:
    """`value` with every numpy array in it made a (nested) list."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {k: _as_lists(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_as_lists(v) for v in value]
    return value
