"""Benchmark hooks on a GL renderer: the floor (the same mesh, a trivial shader, one readback)
and the vertex stage alone. They live with the benchmarks, not in the renderer."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer import shadergen
from renderer.gl import GLRenderer
from renderer.gl.uniforms import light_uniforms, mat32, write_matrix
from renderer.scene import Scene


def draw_floor(
    renderer: GLRenderer, scene: Scene, timings: dict[str, float] | None = None
) -> NDArray[np.uint8]:
    """The benchmark floor: the same mesh, a trivial shader, one RGBA8 readback."""
    with renderer._per_render() as owned:
        return _draw_floor(renderer, scene, owned, timings)


def time_vertex_stage(
    renderer: GLRenderer, scene: Scene, *, ubershader: bool, repeat: int
) -> list[float]:
    """Seconds per vertex-stage pass (transform feedback, rasterizer discarded, no
    readback) over the scene's mesh: the cost that specialisation saves."""
    with renderer._per_render() as owned:
        return _time_vertex_stage(renderer, scene, ubershader, repeat, owned)


# ------------------------------------------------------------------------------ internals


def _draw_floor(
    renderer: GLRenderer, scene: Scene, owned: list[Any], timings: dict[str, float] | None
) -> NDArray[np.uint8]:
    prog = renderer._trivial()
    vbo = renderer._buffer(owned, scene.mesh.positions)
    ibo = renderer._buffer(owned, scene.mesh.indices, np.uint32)
    vao = renderer.ctx.vertex_array(
        prog, [(vbo, "3f", "in_position")], index_buffer=ibo, index_element_size=4
    )
    owned.append(vao)
    write_matrix(prog, "u_mvp", mat32(scene.camera.projection @ scene.camera.view))
    return renderer._draw(scene, vao, 1, owned, timings)[0]


def _time_vertex_stage(
    renderer: GLRenderer, scene: Scene, ubershader: bool, repeat: int, owned: list[Any]
) -> list[float]:
    import moderngl

    key = shadergen.make_key(scene, uber=ubershader, capture=True)
    prog = renderer.cache.get(key, "capture")
    light_uniforms(prog, scene, key)
    renderer._matrices(prog, scene)
    vao = renderer._vertex_arrays(prog, scene, key, owned, indexed=False)
    n = scene.mesh.vertex_count
    out = renderer.ctx.buffer(reserve=n * (14 + 2 * len(key.texgens)) * 4)
    owned.append(out)
    renderer._tf_fbo.use()
    times = []
    for k in range(repeat + 1):
        t0 = time.perf_counter()
        vao.transform(out, mode=moderngl.POINTS, vertices=n)
        renderer.ctx.finish()
        if k:  # the first pass warms the driver
            times.append(time.perf_counter() - t0)
    return times
