"""Byte-built meshes for the tests, as scene-document arrays: boxes with flat faces, UV
spheres, and several parts as one mesh."""

from __future__ import annotations

import math
from typing import Any


def box(lo: list[float], hi: list[float]) -> tuple[list[list[float]], list[list[float]], list[int]]:
    """A box with flat faces (split vertices), as arrays."""
    positions, normals, indices = [], [], []
    for axis in range(3):
        for side in (0, 1):
            n = [0.0, 0.0, 0.0]
            n[axis] = 1.0 if side else -1.0
            u, v = (axis + 1) % 3, (axis + 2) % 3
            quad = []
            for a, b in ((0, 0), (1, 0), (1, 1), (0, 1)):
                p = [0.0, 0.0, 0.0]
                p[axis] = hi[axis] if side else lo[axis]
                p[u] = hi[u] if a else lo[u]
                p[v] = hi[v] if b else lo[v]
                quad.append(p)
            if not side:
                quad = quad[::-1]
            k = len(positions)
            positions += quad
            normals += [n] * 4
            indices += [k, k + 1, k + 2, k, k + 2, k + 3]
    return positions, normals, indices


def sphere(c: list[float], r: float, rings: int = 24, segs: int = 32) -> Any:
    positions, normals, indices = [], [], []
    for i in range(rings + 1):
        th = math.pi * i / rings
        for j in range(segs + 1):
            ph = 2 * math.pi * j / segs
            n = [math.sin(th) * math.cos(ph), math.cos(th), math.sin(th) * math.sin(ph)]
            positions.append([c[k] + r * n[k] for k in range(3)])
            normals.append(n)
    for i in range(rings):
        for j in range(segs):
            a, b = i * (segs + 1) + j, (i + 1) * (segs + 1) + j
            indices += [a, a + 1, b, a + 1, b + 1, b]
    return positions, normals, indices


def arrays(*parts: Any) -> dict[str, Any]:
    positions: list[list[float]] = []
    normals: list[list[float]] = []
    indices: list[int] = []
    for p, n, i in parts:
        indices += [k + len(positions) for k in i]
        positions += p
        normals += n
    return {"arrays": {"positions": positions, "normals": normals, "indices": indices}}
