"""Uniform uploads shared by the passes: lights, matrices, scalars."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.scene import Scene
from renderer.shadergen import ShaderKey

DIFFUSE = {"none": 0, "signed": 1, "clamp": 2}
ATTENUATION = {"none": 0, "spot": 1, "specular": 2}


def set_uniform(prog: Any, name: str, value: Any) -> None:
    """Set a uniform the compiler kept (unused ones are optimised away)."""
    u = prog.get(name, None)
    if u is not None:
        u.value = value


def write_matrix(prog: Any, name: str, data: NDArray[Any]) -> None:
    u = prog.get(name, None)
    if u is not None:
        u.write(np.ascontiguousarray(data, dtype="f4").tobytes())


def light_uniforms(prog: Any, scene: Scene, key: ShaderKey) -> None:
    if key.uber:
        n = len(scene.lights)
        arrays = {
            "u_LP": np.zeros((8, 3)),
            "u_LD": np.zeros((8, 3)),
            "u_LA": np.zeros((8, 3)),
            "u_LK": np.zeros((8, 3)),
            "u_LC": np.zeros((8, 4)),
        }
        for i, light in enumerate(scene.lights):
            arrays["u_LP"][i], arrays["u_LD"][i] = light.position, light.direction
            arrays["u_LA"][i], arrays["u_LK"][i], arrays["u_LC"][i] = light.a, light.k, light.color
        for name, arr in arrays.items():
            write_matrix(prog, name, arr)
        chans = scene.channels
        set_uniform(prog, "u_lighting", [int(c.lighting) for c in chans])
        set_uniform(
            prog,
            "u_mask",
            [sum(1 << i for i in c.lights if i < n) if c.lighting else 0 for c in chans],
        )
        set_uniform(prog, "u_diffuse", [DIFFUSE[c.diffuse] for c in chans])
        set_uniform(prog, "u_atten", [ATTENUATION[c.attenuation] for c in chans])
        set_uniform(prog, "u_matsrc", [int(c.material_source == "vertex") for c in chans])
        set_uniform(prog, "u_ambsrc", [int(c.ambient_source == "vertex") for c in chans])
    else:
        for i in key.lights:
            light = scene.lights[i]
            set_uniform(prog, f"u_P{i}", light.position)
            set_uniform(prog, f"u_D{i}", light.direction)
            set_uniform(prog, f"u_A{i}", light.a)
            set_uniform(prog, f"u_K{i}", light.k)
            set_uniform(prog, f"u_C{i}", tuple(float(c) for c in light.color))
    for p in (0, 1):
        set_uniform(prog, f"u_material{p}", tuple(float(c) for c in scene.material[p]))
        set_uniform(prog, f"u_ambient{p}", tuple(float(c) for c in scene.ambient[p]))
    for k, tg in enumerate(scene.texgens):
        set_uniform(prog, f"u_tm{k}_s", tg.matrix[0])
        set_uniform(prog, f"u_tm{k}_t", tg.matrix[1])


def mat32(m: NDArray[np.floating[Any]]) -> NDArray[np.float32]:
    return np.ascontiguousarray(m.T, dtype=np.float32)  # GL reads matrices column by column
