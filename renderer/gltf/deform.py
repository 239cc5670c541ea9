"""Deformation of a primitive before it is placed: morph targets (glTF 2.0 section 3.7.2.2) and
linear blend skinning (section 3.7.3), with normals by the matching inverse transpose."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer import budget
from renderer.errors import MeshError
from renderer.gltf.container import Gltf, Loc, as_array, as_object
from renderer.mesh import F64


def morph(
    g: Gltf,
    targets: list[Any],
    weights: F64,
    pos: F64,
    nor: F64 | None,
    loc: Loc,
) -> tuple[F64, F64 | None]:
    """pos + sum(w_i * dPOSITION_i), and the same for NORMAL (renormalised by the caller).
    Targets with weight 0 are not read."""
    n = pos.shape[0]
    pos = pos.copy()
    nor = None if nor is None else nor.copy()
    b = budget.current()
    for t, target in enumerate(targets):
        w = float(weights[t])
        if w == 0.0:
            continue
        # each target read is charged to the request's budget (Gltf.accessor); past the
        # deadline the loop stops and frees its thread
        b.check_time("applying morph targets")
        tloc = (*loc, "targets", t)
        target = as_object(target, tloc)
        for name, arr in (("POSITION", pos), ("NORMAL", nor)):
            if name not in target or arr is None:
                continue
            if g.item("accessors", target[name]).get("count") != n:
                raise MeshError(f"target {name} count differs from POSITION's {n}", (*tloc, name))
            arr += w * g.accessor(target[name], types=("VEC3",), use=f"morph target {name}")
    return pos, nor


def morph_weights(
    targets: int,
    mesh: dict[str, Any],
    node: dict[str, Any],
    animated: F64 | None,
    override: tuple[float, ...] | None,
    loc: Loc,
    override_loc: Loc,
) -> F64:
    """The weights in force, first found of: the scene's override, the animation, the node's
    `weights`, the mesh's `weights`, zeros (glTF 2.0 section 3.7.2.2)."""
    for value, where in (
        (override, override_loc),
        (animated, (*loc, "animation")),
        (node.get("weights"), (*loc, "weights")),
        (mesh.get("weights"), (*loc, "weights")),
    ):
        if value is None:
            continue
        arr = np.asarray(value, dtype=np.float64).reshape(-1) if _numbers(value) else None
        if arr is None or not np.isfinite(arr).all():
            raise MeshError("weights must be a list of finite numbers", where)
        if arr.size != targets:
            raise MeshError(
                f"gives {arr.size} weights but the primitive has {targets} morph targets", where
            )
        return arr
    return np.zeros(targets)


def _numbers(value: Any) -> bool:
    if isinstance(value, np.ndarray):
        return True
    return isinstance(value, (list, tuple)) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
    )


def joint_matrices(g: Gltf, skin_index: Any, world_of: Any) -> F64:
    """(J, 4, 4): each joint's world matrix times its inverse bind matrix."""
    skin = g.item("skins", skin_index)
    loc = g.loc("skins", skin_index)
    joints = as_array(skin.get("joints"), (*loc, "joints"))
    if not joints:
        raise MeshError("a skin needs at least one joint", (*loc, "joints"))
    if "inverseBindMatrices" in skin:
        # glTF allows more matrices than joints: the accessor's whole count is charged to
        # the request's budget before it is read (a claim of 12M for two joints is a 413)
        ibm = g.accessor(skin["inverseBindMatrices"], types=("MAT4",), use="inverseBindMatrices")
        if ibm.shape[0] < len(joints):
            raise MeshError(
                f"has {ibm.shape[0]} matrices for {len(joints)} joints",
                (*loc, "inverseBindMatrices"),
            )
        inverse_bind = ibm[: len(joints)].reshape(-1, 4, 4).transpose(0, 2, 1)  # column-major
    else:
        inverse_bind = np.tile(np.eye(4), (len(joints), 1, 1))
    worlds = np.stack([world_of(j, (*loc, "joints", k)) for k, j in enumerate(joints)])
    out: F64 = worlds @ inverse_bind
    return out


def skin(
    g: Gltf,
    attrs: dict[str, Any],
    joints: F64,
    pos: F64,
    nor: F64 | None,
    loc: Loc,
    warnings: list[str] | None = None,
) -> tuple[F64, F64 | None, NDArray[np.bool_]]:
    """Positions and normals under sum(w_k * joint_matrix[j_k]) for every JOINTS_n/WEIGHTS_n
    set. Normals go by the cofactor matrix (det x inverse transpose, so the same direction
    after normalising, signed by det); returns which vertices' matrices mirror (det < 0).

    Weights that do not sum to 1 (a validator error, but published files have sums as low as
    0.18) are divided by their sum, as viewers do on load, with a warning; a vertex whose
    weights are all zero follows the skin's first joint (joints[0], the root of the skins we
    know), also with a warning."""
    n = pos.shape[0]
    sets_j: list[NDArray[np.int64]] = []
    sets_w: list[F64] = []
    for s in range(4):
        jn, wn = f"JOINTS_{s}", f"WEIGHTS_{s}"
        if jn not in attrs and wn not in attrs:
            break
        if jn not in attrs or wn not in attrs:
            raise MeshError(f"{jn} and {wn} come in pairs", (*loc, "attributes"))
        for name in (jn, wn):
            if g.item("accessors", attrs[name]).get("count") != n:
                raise MeshError(f"count differs from POSITION's {n}", (*loc, "attributes", name))
        j = g.accessor(
            attrs[jn], as_float=False, types=("VEC4",), components=(5121, 5123), use=jn
        ).astype(np.int64)
        w = g.accessor(attrs[wn], types=("VEC4",), use=wn)
        if j.size and int(j.max()) >= joints.shape[0]:
            raise MeshError(
                f"names joint {int(j.max())} of a skin with {joints.shape[0]}",
                (*loc, "attributes", jn),
            )
        sets_j.append(j)
        sets_w.append(w)
    if not sets_j:
        raise MeshError("a skinned primitive needs JOINTS_0 and WEIGHTS_0", (*loc, "attributes"))
    total = np.sum([w.sum(axis=1) for w in sets_w], axis=0)
    # glTF 2.0 section 3.7.3.3 asks for sums of 1 within what the component type resolves:
    # 1e-3 covers 8-bit normalised weights (1/255 a step, over up to 4 rounded values)
    off = np.abs(total - 1.0) > 1e-3
    if off.any():
        zero = total <= 0.0
        scale = np.where(zero | ~off, 1.0, 1.0 / np.where(zero, 1.0, total))
        sets_w = [w * scale[:, None] for w in sets_w]
        if zero.any():
            # all-zero weights: the skin's first joint, with full weight
            sets_w[0] = sets_w[0].copy()
            sets_w[0][zero] = (1.0, 0.0, 0.0, 0.0)
            sets_j[0] = sets_j[0].copy()
            sets_j[0][zero] = 0
        if warnings is not None:
            where = ".".join(str(p) for p in loc)
            renorm = int((off & ~zero).sum())
            msg = f"{where}: {renorm} vertex weight sum(s) not 1 (as low as {float(total[off].min()):.3g}): renormalised"
            if zero.any():
                msg += f"; {int(zero.sum())} all-zero weight set(s) bound to the skin's first joint"
            warnings.append(msg)
    m = np.zeros((n, 4, 4))
    for j, w in zip(sets_j, sets_w, strict=True):
        m += np.einsum("nk,nkij->nij", w, joints[j])
    out_pos = np.einsum("nij,nj->ni", m[:, :3, :3], pos) + m[:, :3, 3]
    a, b, c = m[:, :3, 0], m[:, :3, 1], m[:, :3, 2]
    det = np.einsum("ni,ni->n", a, np.cross(b, c))
    out_nor = None
    if nor is not None:
        cof = np.stack([np.cross(b, c), np.cross(c, a), np.cross(a, b)], axis=2)
        out_nor = np.einsum("nij,nj->ni", cof, nor) * np.sign(det)[:, None]
    return out_pos, out_nor, det < 0
