"""Builtin shapes: deterministic meshes made from a name and a detail level."""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.errors import LimitError, MeshError
from renderer.mesh import F64, Mesh, MeshLimits, check_counts, normalize_rows


def _grid_indices(nu: int, nv: int) -> NDArray[np.uint32]:
    """Triangles of an nu x nv grid that wraps in both directions."""
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    tris = np.stack([np.stack([a, b, c], -1), np.stack([a, c, d], -1)], axis=2)
    return tris.reshape(-1, 3).astype(np.uint32)


def _tube(center: F64, normal: F64, binormal: F64, radius: float, nv: int) -> tuple[F64, F64, F64]:
    theta = np.arange(nv) * (2 * np.pi / nv)
    ct, st = np.cos(theta)[None, :, None], np.sin(theta)[None, :, None]
    offs = ct * normal[:, None, :] + st * binormal[:, None, :]
    pos = center[:, None, :] + radius * offs
    nu = center.shape[0]
    u = np.repeat(np.arange(nu) / nu, nv)
    v = np.tile(np.arange(nv) / nv, nu)
    return pos.reshape(-1, 3), offs.reshape(-1, 3), np.stack([u, v], -1)


def builtin(name: str, detail: int, limits: MeshLimits | None = None) -> Mesh:
    """A builtin shape. Shapes are deterministic, so each (name, detail) is built once and
    shared, read-only (the icosphere of detail 5 takes about 5 ms to subdivide). The limits are
    checked on the vertex count before anything is built."""
    count = builtin_vertex_count(name, detail)
    if limits is not None and count > limits.max_vertices:
        raise LimitError(
            ("mesh",),
            f"builtin {name} of detail {detail} has {count} vertices; the limit is {limits.max_vertices}",
        )
    mesh = _builtin(name, detail)
    check_counts(mesh, limits)  # its coordinates are ours, within every bound
    return mesh


# builtins kept between requests, in bytes of their arrays, least recently used dropped first:
# a sphere of detail 8 (655,362 vertices) is about 60 MiB and took 894 ms to build
BUILTIN_CACHE_BYTES = 384 << 20
_kept: OrderedDict[tuple[str, int], Mesh] = OrderedDict()
_kept_lock = threading.Lock()


def _mesh_bytes(mesh: Mesh) -> int:
    arrays = (mesh.positions, mesh.normals, mesh.indices, mesh.uv0, mesh.uv1)
    return sum(a.nbytes for a in arrays if a is not None)


def builtin_vertex_count(name: str, detail: int) -> int:
    counts: dict[str, int] = {
        "sphere": 10 * 4**detail + 2,
        "torus": (8 << detail) * (4 << detail),
        "knot": (32 << detail) * (2 << detail),
        "cube": 24,
    }
    if name not in counts:
        raise MeshError(f"unknown builtin {name!r}", ("mesh", "builtin"))
    return counts[name]


def _builtin(name: str, detail: int) -> Mesh:
    """The shared, read-only builtin: built once while it fits BUILTIN_CACHE_BYTES (two
    threads asking at once may both build it; the shapes are deterministic, so either copy is
    the same)."""
    with _kept_lock:
        mesh = _kept.get((name, detail))
        if mesh is not None:
            _kept.move_to_end((name, detail))
            return mesh
    mesh = _make_builtin(name, detail)
    for arr in (mesh.positions, mesh.normals, mesh.indices, mesh.uv0):
        if arr is not None:
            arr.flags.writeable = False
    size = _mesh_bytes(mesh)
    if size <= BUILTIN_CACHE_BYTES:
        with _kept_lock:
            _kept[(name, detail)] = mesh
            while sum(_mesh_bytes(m) for m in _kept.values()) > BUILTIN_CACHE_BYTES:
                _kept.popitem(last=False)
    return mesh


def _make_builtin(name: str, detail: int) -> Mesh:
    if name == "sphere":
        import trimesh  # deferred: trimesh is only needed for this shape

        ico = trimesh.creation.icosphere(subdivisions=detail, radius=1.0)
        pos = np.asarray(ico.vertices, dtype=np.float64)
        idx = np.asarray(ico.faces, dtype=np.uint32)
        nor = normalize_rows(pos)
        uv = np.stack(
            [
                0.5 + np.arctan2(pos[:, 0], pos[:, 2]) / (2 * np.pi),
                0.5 + np.arcsin(np.clip(pos[:, 1], -1, 1)) / np.pi,
            ],
            -1,
        )
        return Mesh(pos, nor, idx, uv0=uv)
    if name == "torus":
        nu, nv = 8 << detail, 4 << detail
        phi = np.arange(nu) * (2 * np.pi / nu)
        center = 0.7 * np.stack([np.cos(phi), np.sin(phi), np.zeros(nu)], -1)
        normal = np.stack([np.cos(phi), np.sin(phi), np.zeros(nu)], -1)
        binormal = np.tile([0.0, 0.0, 1.0], (nu, 1))
        pos, nor, uv = _tube(center, normal, binormal, 0.3, nv)
        return Mesh(pos, nor, _grid_indices(nu, nv), uv0=uv)
    if name == "knot":
        # A (2, 3) torus knot tube; the Frenet frame of a closed curve is periodic, so no seam.
        nu, nv = 32 << detail, 2 << detail
        t = np.arange(nu) * (2 * np.pi / nu)

        def curve(t: NDArray[np.floating[Any]]) -> F64:
            r = 0.55 + 0.25 * np.cos(3 * t)
            out: F64 = np.stack([r * np.cos(2 * t), r * np.sin(2 * t), 0.25 * np.sin(3 * t)], -1)
            return out

        h = 1e-4
        c = curve(t)
        d1 = (curve(t + h) - curve(t - h)) / (2 * h)
        d2 = (curve(t + h) - 2 * c + curve(t - h)) / (h * h)
        tangent = normalize_rows(d1)
        binormal = normalize_rows(np.cross(d1, d2))
        normal = np.cross(binormal, tangent)
        # (normal, -binormal, tangent) is the torus's handedness, so triangles face outwards
        pos, nor, uv = _tube(c, normal, -binormal, 0.12, nv)
        return Mesh(pos, nor, _grid_indices(nu, nv), uv0=uv)
    if name == "cube":
        # 24 vertices: each face its own four, so every face keeps its flat normal.
        pos_l: list[F64] = []
        nor_l: list[F64] = []
        uv_l: list[tuple[float, float]] = []
        idx_l: list[tuple[int, int, int]] = []
        for axis in range(3):
            for sign in (1.0, -1.0):
                n = np.zeros(3)
                n[axis] = sign
                u_ax, v_ax = np.roll(np.eye(3), -(axis + 1), axis=0)[:2] * np.array([[sign], [1.0]])
                base = len(pos_l)
                for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                    pos_l.append(n + du * u_ax + dv * v_ax)
                    nor_l.append(n)
                    uv_l.append(((du + 1) / 2, (dv + 1) / 2))
                idx_l += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
        return Mesh(
            0.5 * np.array(pos_l),
            np.array(nor_l),
            np.array(idx_l, dtype=np.uint32),
            uv0=np.array(uv_l, dtype=np.float64),
        )
    raise MeshError(f"unknown builtin {name!r}", ("mesh", "builtin"))
