"""What the outline methods read of a mesh: each triangle's material, and the crease and
material-boundary edges (vertices welded by position)."""

from __future__ import annotations

import math
import weakref

import numpy as np
from numpy.typing import NDArray

from renderer.mesh import Mesh, smooth_normals, weld


def _material_id(material: int | None) -> float:
    return 1.0 if material is None else material + 2.0  # glTF's default material is 1


def material_ids(mesh: Mesh) -> NDArray[np.int64] | None:
    """Each triangle's glTF material (-1: the default one), or None for a mesh of one."""
    if len({p.material for p in mesh.primitives}) < 2:
        return None
    ids = np.full(mesh.triangle_count, -1, np.int64)
    for p in mesh.primitives:
        material = -1 if p.material is None else p.material
        ids[p.first_triangle : p.first_triangle + p.triangle_count] = material
    return ids


def crease_edges(
    mesh: Mesh, material_of: NDArray[np.int64] | None, crease_angle: float
) -> NDArray[np.float64]:
    """(E, 2, 3) end points of the edges shared by exactly two triangles (vertices welded by
    position, as glTF splits them at hard edges) whose faces bend by more than `crease_angle`
    degrees or have different materials. Kept per mesh and angle while the mesh lives (the
    frames of a turntable share one)."""
    kept = _CREASES.setdefault(mesh, {})
    found = kept.get(crease_angle)
    if found is None:
        found = kept[crease_angle] = _crease_edges(mesh, material_of, crease_angle)
    return found


_CREASES: weakref.WeakKeyDictionary[Mesh, dict[float, NDArray[np.float64]]] = (
    weakref.WeakKeyDictionary()
)


def _crease_edges(
    mesh: Mesh, material_of: NDArray[np.int64] | None, crease_angle: float
) -> NDArray[np.float64]:
    if not mesh.triangle_count:
        return np.zeros((0, 2, 3))
    tris = np.asarray(mesh.indices, np.int64).reshape(-1, 3)
    first, welded = weld(mesh.positions)
    positions = np.asarray(mesh.positions, np.float64)[first]
    faces = welded[tris]
    p = positions[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    length = np.linalg.norm(n, axis=1)
    n = n / np.where(length > 0, length, 1.0)[:, None]
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    owner = np.tile(np.arange(len(faces)), 3)
    # degenerate triangles have no face to bend
    valid = np.tile(length > 0, 3) & (e[:, 0] != e[:, 1])
    e, owner = np.sort(e[valid], axis=1), owner[valid]
    keys = e[:, 0] * len(positions) + e[:, 1]
    order = np.argsort(keys, kind="stable")
    keys, owner = keys[order], owner[order]
    _, start, count = np.unique(keys, return_index=True, return_counts=True)
    pair = start[count == 2]  # shared by exactly two faces
    f0, f1 = owner[pair], owner[pair + 1]
    bend = (n[f0] * n[f1]).sum(axis=1) < math.cos(math.radians(crease_angle))
    if material_of is not None:
        bend |= material_of[f0] != material_of[f1]
    chosen = keys[pair[bend]]
    ends = np.stack([chosen // len(positions), chosen % len(positions)], axis=1)
    return np.asarray(positions[ends], np.float64)


def hull_normals(mesh: Mesh) -> NDArray[np.float64]:
    """The normals the hull extrudes along: the mesh's own, except where vertices at one
    position disagree (a hard edge, glTF's split vertices), which take the area-weighted normal
    of every face at that position, so that the pushed-out hull stays closed there (it opened
    at every hard edge of a voxel model: a dashed outline). A mesh without such a position gets
    its own normals back (the same array: the same bytes as ever). Kept per mesh."""
    found = _HULL_NORMALS.get(mesh)
    if found is None:
        found = _HULL_NORMALS[mesh] = _hull_normals(mesh)
    return found


_HULL_NORMALS: weakref.WeakKeyDictionary[Mesh, NDArray[np.float64]] = weakref.WeakKeyDictionary()


def _hull_normals(mesh: Mesh) -> NDArray[np.float64]:
    n = mesh.normals
    if not mesh.triangle_count:
        return n
    first, group = weld(mesh.positions)
    differs = np.any(n[first][group] != n, axis=1)
    if not differs.any():
        return n
    split = np.zeros(len(first), bool)
    split[group[differs]] = True
    chosen = split[group]
    out = np.array(n, np.float64, copy=True)
    out[chosen] = smooth_normals(mesh.positions, mesh.indices)[chosen]
    return out
