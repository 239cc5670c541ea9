"""The lit pass: the specialised program of the scene's key (per batch, for glTF materials)
draws the images, and transform feedback of its vertex stage captures the per-vertex values."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer import gx, shadergen
from renderer.gl import released
from renderer.gl.base import Frame
from renderer.gl.outline import OutlinePass
from renderer.gl.shadows import ShadowPass
from renderer.gl.uniforms import light_uniforms, set_uniform
from renderer.gx.evaluate import VertexResult, sampled_texels
from renderer.gx.lighting import ChannelResult
from renderer.scene import CHANNELS, Batch, Scene, batch_scene, draw_order
from renderer.shadergen import ShaderKey


class LitPass(OutlinePass, ShadowPass):
    def _passes(
        self,
        scene: Scene,
        key: ShaderKey,
        setup: Callable[[Any, Scene, ShaderKey], None],
        content: Callable[[Any], list[tuple[Any, str, str]]],
        owned: list[Any],
    ) -> Callable[[], None]:
        """What draws the scene's triangles, lines and points. Without batches: the whole index
        buffer with the scene's program. With batches (Scene.batches): each batch with the
        program of its own key (the same shape; its textures' sizes and samplers, its alpha
        test), its culling, and BLEND batches last, back to front, blended. Lines and points
        come last, with the scene's program. `setup` sets a program's uniforms and textures for
        a scene, `content` gives a program's attributes."""
        import moderngl

        mesh = scene.mesh
        ibo = self._buffer(owned, mesh.indices, np.uint32) if mesh.triangle_count else None
        plans: list[tuple[Batch | None, Scene, ShaderKey, Any]] = []
        if scene.batches:
            for batch in draw_order(scene):
                view = batch_scene(scene, batch)
                bkey = shadergen.make_key(view, key.images, uber=key.uber)
                plans.append((batch, view, bkey, self.cache.get(bkey, "draw")))
        elif ibo is not None:
            plans.append((None, scene, key, self.cache.get(key, "draw")))
        raw = [
            (mode, arr)
            for mode, arr in ((moderngl.LINES, mesh.lines), (moderngl.POINTS, mesh.points))
            if arr is not None and arr.size
        ]
        elements = [(mode, self._buffer(owned, arr, np.uint32)) for mode, arr in raw]
        # with batches, each batch's points and lines are drawn with its own material inputs
        # (a textured point cloud samples its base-colour texture, not the white placeholder)
        batch_elements: list[tuple[Batch, Scene, ShaderKey, Any, int, Any]] = []
        if scene.batches and raw:
            for plan_batch, view, bkey, prog in plans:
                assert plan_batch is not None
                batch = plan_batch
                lo, hi = batch.first_vertex, batch.first_vertex + batch.vertex_count
                for mode, arr in raw:
                    first = arr.reshape(len(arr), -1)[:, 0]
                    mine = arr[(first >= lo) & (first < hi)]
                    if mine.size:
                        buf = self._buffer(owned, np.ascontiguousarray(mine), np.uint32)
                        batch_elements.append((batch, view, bkey, prog, mode, buf))
            elements = []
        vaos: dict[tuple[int, int], Any] = {}

        def vao_for(prog: Any, index: Any) -> Any:
            vao = vaos.get((id(prog), id(index)))
            if vao is None:
                vao = vaos[(id(prog), id(index))] = self.ctx.vertex_array(
                    prog, content(prog), index_buffer=index, index_element_size=4
                )
                owned.append(vao)
            return vao

        def render() -> None:
            for batch, view, bkey, prog in plans:
                setup(prog, view, bkey)
                if batch is None:
                    released.draw(vao_for(prog, ibo), moderngl.TRIANGLES)
                    continue
                if batch.alpha == "mask":
                    set_uniform(prog, "u_alpha_cutoff", batch.cutoff)
                self._cull(batch.cull)
                if batch.alpha == "blend":
                    self.ctx.enable(moderngl.BLEND)
                    self.ctx.blend_func = (
                        moderngl.SRC_ALPHA,
                        moderngl.ONE_MINUS_SRC_ALPHA,
                        moderngl.ONE,
                        moderngl.ONE_MINUS_SRC_ALPHA,
                    )
                if batch.triangle_count:
                    released.draw(
                        vao_for(prog, ibo),
                        moderngl.TRIANGLES,
                        vertices=3 * batch.triangle_count,
                        first=3 * batch.first_triangle,
                    )
                self.ctx.disable(moderngl.BLEND)
            if key.outline and ibo is not None and scene.outline is not None:
                self._outline(scene, ibo, owned, vao_for)
            if elements:
                # glTF points and lines: one pixel wide, lit like the triangles
                prog = self.cache.get(key, "draw")
                setup(prog, scene, key)
                for mode, index in elements:
                    released.draw(vao_for(prog, index), mode)
            for batch, view, bkey, prog, mode, index in batch_elements:
                setup(prog, view, bkey)
                if batch.alpha == "mask":
                    set_uniform(prog, "u_alpha_cutoff", batch.cutoff)
                released.draw(vao_for(prog, index), mode)

        return render

    def _draw_images(
        self,
        scene: Scene,
        key: ShaderKey,
        setup: Callable[[Any, Scene, ShaderKey], None],
        content: Callable[[Any], list[tuple[Any, str, str]]],
        owned: list[Any],
        timings: dict[str, float],
    ) -> dict[str, NDArray[np.uint8]]:
        """The key's images, drawn in the passes _image_passes gives (the final image alone
        when it is multisampled or outlined), in the key's order."""
        drawn: dict[str, NDArray[np.uint8]] = {}
        for pkey, samples in self._image_passes(scene, key):
            render = self._passes(scene, pkey, setup, content, owned)
            pixels = self._draw(scene, None, len(pkey.images), owned, timings, render, samples)
            drawn.update(zip(pkey.images, pixels, strict=True))
        return {name: drawn[name] for name in key.images}

    def _capture(
        self, scene: Scene, key: ShaderKey, timings: dict[str, float], owned: list[Any]
    ) -> VertexResult:
        """Transform feedback of the vertex stage: the GPU's own per-vertex values."""
        import moderngl

        ckey = shadergen.make_key(scene, uber=key.uber, capture=True)
        prog = self.cache.get(ckey, "capture")
        light_uniforms(prog, scene, ckey)
        self._matrices(prog, scene)
        vao = self._vertex_arrays(prog, scene, ckey, owned, indexed=False)
        n = scene.mesh.vertex_count
        ntg = len(ckey.texgens)
        width = 3 + 3 + 4 + 4 + 2 * ntg
        out = self.ctx.buffer(reserve=n * width * 4)
        owned.append(out)
        t0 = time.perf_counter()
        self._tf_fbo.use()
        vao.transform(out, mode=moderngl.POINTS, vertices=n)
        data = np.frombuffer(out.read(), dtype=np.float32).reshape(n, width).astype(np.float64)
        timings["lighting"] = (time.perf_counter() - t0) * 1e3
        fast = scene.accuracy == "fast"
        pair0, pair1 = data[:, 6:10], data[:, 10:14]
        channels = {
            "color0": ChannelResult(pair0[:, :3]),
            "alpha0": ChannelResult(pair0[:, 3:4]),
            "color1": ChannelResult(pair1[:, :3]),
            "alpha1": ChannelResult(pair1[:, 3:4]),
        }
        result = VertexResult(data[:, 0:3], data[:, 3:6], channels, fast=fast)
        result.texcoords = [data[:, 14 + 2 * k : 16 + 2 * k] for k in range(ntg)]
        result.texels = sampled_texels(scene, result.texcoords, fast)
        return result

    def _render_gpu(
        self,
        scene: Scene,
        key: ShaderKey,
        capture: bool,
        timings: dict[str, float],
        owned: list[Any],
    ) -> Frame:
        vertices = None
        if capture:
            vertices = self._capture(scene, key, timings, owned)
            if scene.outputs.vertex_detail:
                _attach_detail(vertices, gx.evaluate(scene, detail=True))
        images: dict[str, NDArray[np.uint8]] = {}
        if key.images:
            uploaded: dict[tuple[Any, ...], Any] = {}

            def setup(prog: Any, view: Scene, bkey: ShaderKey) -> None:
                light_uniforms(prog, view, bkey)
                self._matrices(prog, view)
                self._konst(prog, view)
                self._textures(prog, view, bkey, owned, uploaded)
                self._bind_shadows(prog, view, bkey)

            attributes = self._attributes(scene, owned)
            images = self._draw_images(scene, key, setup, attributes, owned, timings)
        return Frame(images, vertices, key, timings)


def _attach_detail(gpu: VertexResult, cpu: VertexResult) -> None:
    """Per-light detail comes from the CPU reference (the GPU captures channel outputs only)."""
    for name in CHANNELS:
        gpu.channels[name].sum = cpu.channels[name].sum
        gpu.channels[name].lights = cpu.channels[name].lights
