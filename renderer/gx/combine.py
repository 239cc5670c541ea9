"""Combine stages (semantics.md section 8, the console's TEV form) on given inputs."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from renderer.scene import Stage, StageOp

F64 = NDArray[np.float64]


def _input(name: str, alpha_op: bool, prev: F64, tex: F64, ras: F64, konst: F64) -> F64:
    """One input as (N, 3) for the colour op or (N, 1) for the alpha op, in [0, 1]."""
    n = prev.shape[0]
    width = 1 if alpha_op else 3
    if name in ("one", "half", "zero"):
        return np.full((n, width), {"one": 1.0, "half": 0.5, "zero": 0.0}[name])
    base, _, suffix = name.partition("_")
    src = {"prev": prev, "texture": tex, "raster": ras, "konst": konst}[base]
    if alpha_op or suffix == "alpha":
        return np.repeat(src[:, 3:4], width, axis=1)
    return src[:, :3]


def _op(op: StageOp, alpha: bool, prev: F64, tex: F64, ras: F64, konst: F64, hardware: bool) -> F64:
    a, b, c, d = (_input(x, alpha, prev, tex, ras, konst) for x in (op.a, op.b, op.c, op.d))
    out = np.clip(op.scale * (d + (1.0 - c) * a + c * b + op.bias), 0.0, 1.0)
    return np.floor(out * 255.0 + 0.5) / 255.0 if hardware else out


def combine(
    stages: Sequence[Stage],
    pairs: tuple[F64, F64],
    textures: Sequence[F64 | None],
    hardware: bool,
) -> F64:
    """RGBA in [0, 1] after the last stage. `pairs` are the rasterised pair colours (N, 4) in
    [0, 1]; `textures[s]` is what stage s sampled (N, 4) in [0, 1], or None. In hardware
    accuracy every stage output is rounded to 8 bits. The first stage's `prev` is zero."""
    n = pairs[0].shape[0]
    prev = np.zeros((n, 4))
    for s, stage in enumerate(stages):
        tex = textures[s] if textures[s] is not None else np.zeros((n, 4))
        assert tex is not None
        ras = (
            pairs[0]
            if stage.raster == "pair0"
            else pairs[1]
            if stage.raster == "pair1"
            else np.zeros((n, 4))
        )
        konst = np.broadcast_to(np.asarray(stage.konst, dtype=np.float64) / 255.0, (n, 4))
        colour = _op(stage.color, False, prev, tex, ras, konst, hardware)
        alpha = _op(stage.alpha, True, prev, tex, ras, konst, hardware)
        prev = np.concatenate([colour, alpha], axis=1)
    return prev
