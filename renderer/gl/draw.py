"""Drawing a scene: program from the cache, per-render buffers, transform-feedback capture of the
per-vertex values, the draw into RGBA8 attachments, readback.

Every per-render GL object is released before `render` returns (context_gc: the references are
dropped and ctx.gc() runs on the GL thread); programs and the context live as long as the
renderer. One renderer belongs to one thread.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer import gx, shadergen
from renderer.gl.context import create_context, renderer_name
from renderer.gx.combine import combine
from renderer.gx.evaluate import VertexResult, eye_space, sampled_texels, vertex_colours
from renderer.gx.lighting import ChannelResult
from renderer.gx.sampling import sample
from renderer.mesh import normalize_rows
from renderer.scene import CHANNELS, Batch, Scene, batch_scene, draw_order
from renderer.shadergen import ShaderKey

F32 = NDArray[np.float32]
# render targets kept between renders, in bytes (colour and depth): a 2048x2048 frame of one
# image, or a few 512x512 sets, fit; larger frames are allocated per render
TARGET_CACHE_BYTES = 32 << 20
# pixels a band of the reference pixel-rate path evaluates at once (about 150 MB of float64
# working set); a test lowers it to prove the bands invisible
REFERENCE_BAND_PIXELS = 1 << 18
DIFFUSE = {"none": 0, "signed": 1, "clamp": 2}
ATTENUATION = {"none": 0, "spot": 1, "specular": 2}


@dataclass
class Frame:
    images: dict[str, NDArray[np.uint8]]  # name -> (H, W, 4), row 0 at the top; read-only
    vertices: VertexResult | None
    key: ShaderKey
    timings_ms: dict[str, float] = field(default_factory=dict)


@dataclass
class CacheStats:
    hits: int = 0
    misses: int = 0
    compile_ms: list[float] = field(default_factory=list)


class ProgramCache:
    """Programs keyed by (shader key, host settings); least recently used evicted. Called
    inside GLRenderer._per_render, which has made the context current."""

    def __init__(self, ctx: Any, capacity: int = 128) -> None:
        self.ctx = ctx
        self.capacity = capacity
        self.programs: OrderedDict[tuple[ShaderKey, str], Any] = OrderedDict()
        self.stats = CacheStats()

    def get(self, key: ShaderKey, host: str = "") -> Any:
        ident = (key, host)  # frozen dataclasses: hashing them is cheaper than serialising
        prog = self.programs.get(ident)
        if prog is not None:
            self.stats.hits += 1
            self.programs.move_to_end(ident)
            return prog
        self.stats.misses += 1
        t0 = time.perf_counter()
        src = shadergen.generate(key)
        prog = self.ctx.program(
            vertex_shader=src.vertex,
            fragment_shader=src.fragment,
            varyings=list(src.varyings) if src.varyings else (),
        )
        self.stats.compile_ms.append((time.perf_counter() - t0) * 1e3)
        self.programs[ident] = prog
        while len(self.programs) > self.capacity:
            self.programs.popitem(last=False)  # released by the next ctx.gc()
        return prog

    def clear(self) -> None:
        self.programs.clear()


def make_current(ctx: Any) -> None:
    """Make `ctx` the thread's current context. GL calls go to whichever context is current,
    and creating or releasing another context in the thread changes that; moderngl does not
    switch back by itself, so a renderer's draws would reach the other context's objects (or
    fail). Entering without leaving: moderngl's exit leaves no context current, even when
    nested. About 1 us where `ctx` is current already."""
    ctx.__enter__()


def _set(prog: Any, name: str, value: Any) -> None:
    """Set a uniform the compiler kept (unused ones are optimised away)."""
    u = prog.get(name, None)
    if u is not None:
        u.value = value


def _write(prog: Any, name: str, data: NDArray[Any]) -> None:
    u = prog.get(name, None)
    if u is not None:
        u.write(np.ascontiguousarray(data, dtype="f4").tobytes())


def _light_uniforms(prog: Any, scene: Scene, key: ShaderKey) -> None:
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
            _write(prog, name, arr)
        chans = scene.channels
        _set(prog, "u_lighting", [int(c.lighting) for c in chans])
        _set(
            prog,
            "u_mask",
            [sum(1 << i for i in c.lights if i < n) if c.lighting else 0 for c in chans],
        )
        _set(prog, "u_diffuse", [DIFFUSE[c.diffuse] for c in chans])
        _set(prog, "u_atten", [ATTENUATION[c.attenuation] for c in chans])
        _set(prog, "u_matsrc", [int(c.material_source == "vertex") for c in chans])
        _set(prog, "u_ambsrc", [int(c.ambient_source == "vertex") for c in chans])
    else:
        for i in key.lights:
            light = scene.lights[i]
            _set(prog, f"u_P{i}", light.position)
            _set(prog, f"u_D{i}", light.direction)
            _set(prog, f"u_A{i}", light.a)
            _set(prog, f"u_K{i}", light.k)
            _set(prog, f"u_C{i}", tuple(float(c) for c in light.color))
    for p in (0, 1):
        _set(prog, f"u_material{p}", tuple(float(c) for c in scene.material[p]))
        _set(prog, f"u_ambient{p}", tuple(float(c) for c in scene.ambient[p]))
    for k, tg in enumerate(scene.texgens):
        _set(prog, f"u_tm{k}_s", tg.matrix[0])
        _set(prog, f"u_tm{k}_t", tg.matrix[1])


def _mat(m: NDArray[np.floating[Any]]) -> NDArray[np.float32]:
    return np.ascontiguousarray(m.T, dtype=np.float32)  # GL reads matrices column by column


class GLRenderer:
    """Owns one GL context and its program cache. Not thread-safe: use it from one thread."""

    def __init__(self, ctx: Any | None = None, *, ubershader: bool = False) -> None:
        self.ctx = ctx if ctx is not None else create_context()
        self.cache = ProgramCache(self.ctx)
        self.ubershader = ubershader
        self.renderer = renderer_name(self.ctx)
        self._gbuffer: dict[tuple[str, ...], Any] = {}
        self._targets: OrderedDict[tuple[int, int, int, str], tuple[Any, list[Any], Any, int]]
        self._targets = OrderedDict()
        self._trivial_prog: Any = None
        make_current(self.ctx)
        # A surfaceless EGL context has no default framebuffer, and any draw, transform
        # feedback with the rasterizer discarded included, needs a complete one bound
        # (GL_INVALID_FRAMEBUFFER_OPERATION otherwise, seen on Mesa llvmpipe).
        self._tf_target = self.ctx.renderbuffer((1, 1), 4)
        self._tf_fbo = self.ctx.framebuffer(color_attachments=[self._tf_target])

    def release(self) -> None:
        """Drop every GL object, then the context. Safe to call twice."""
        if self.ctx is None:
            return
        make_current(self.ctx)
        self.cache.clear()
        self._gbuffer = {}
        self._targets.clear()
        self._trivial_prog = self._tf_fbo = self._tf_target = None
        self.ctx.gc()
        self.ctx.release()
        self.ctx = None

    # -------------------------------------------------------------------------------- public

    def render(
        self,
        scene: Scene,
        *,
        images: tuple[str, ...] | None = None,
        capture: bool | None = None,
        ubershader: bool | None = None,
    ) -> Frame:
        """Images (and the per-vertex values, when the scene asks for them) of one scene."""
        want = scene.outputs.images if images is None else images
        capture = scene.outputs.vertices if capture is None else capture
        uber = self.ubershader if ubershader is None else ubershader
        uber = uber and scene.accuracy != "reference"
        key = shadergen.make_key(scene, want, uber=uber)
        timings: dict[str, float] = {}
        with self._per_render() as owned:
            if scene.accuracy == "reference":
                return self._render_reference(scene, key, capture, timings, owned)
            return self._render_gpu(scene, key, capture, timings, owned)

    def draw_floor(
        self, scene: Scene, timings: dict[str, float] | None = None
    ) -> NDArray[np.uint8]:
        """The benchmark floor: the same mesh, a trivial shader, one RGBA8 readback."""
        with self._per_render() as owned:
            return self._draw_floor(scene, owned, timings)

    def time_vertex_stage(self, scene: Scene, *, ubershader: bool, repeat: int) -> list[float]:
        """Seconds per vertex-stage pass (transform feedback, rasterizer discarded, no
        readback) over the scene's mesh: the cost that specialisation saves."""
        with self._per_render() as owned:
            return self._time_vertex_stage(scene, ubershader, repeat, owned)

    # ------------------------------------------------------------------------------ internals

    @contextmanager
    def _per_render(self) -> Iterator[list[Any]]:
        """This renderer's context made current, and the one GC policy (context_gc) for
        per-render GL objects: they go in the yielded list and are built by a function called
        inside the block, so that when the block ends the list is the last reference; dropping
        it queues each object, and ctx.gc() releases them on the GL thread before the caller
        returns."""
        import moderngl

        owned: list[Any] = []
        make_current(self.ctx)
        try:
            yield owned
        finally:
            scratch_targets = any(isinstance(obj, moderngl.Framebuffer) for obj in owned)
            # moderngl's ctx.fbo holds the framebuffer last used: bind a kept one, or a
            # per-render framebuffer (the large ones) and its targets outlived the render
            # until the next render's gc. A 4096x4096 render's 7 targets and depth are 512 MiB.
            self._tf_fbo.use()
            owned.clear()
            self.ctx.gc()
            if scratch_targets:
                # llvmpipe frees a deleted target's memory only when a later scene is
                # flushed: a 1x1 clear now, rather than the next request's draw
                self._tf_fbo.clear()
                self.ctx.finish()

    def _draw_floor(
        self, scene: Scene, owned: list[Any], timings: dict[str, float] | None
    ) -> NDArray[np.uint8]:
        prog = self._trivial()
        vbo = self._buffer(owned, scene.mesh.positions)
        ibo = self._buffer(owned, scene.mesh.indices, np.uint32)
        vao = self.ctx.vertex_array(
            prog, [(vbo, "3f", "in_position")], index_buffer=ibo, index_element_size=4
        )
        owned.append(vao)
        _write(prog, "u_mvp", _mat(scene.camera.projection @ scene.camera.view))
        return self._draw(scene, vao, 1, owned, timings)[0]

    def _time_vertex_stage(
        self, scene: Scene, ubershader: bool, repeat: int, owned: list[Any]
    ) -> list[float]:
        import moderngl

        key = shadergen.make_key(scene, uber=ubershader, capture=True)
        prog = self.cache.get(key, "capture")
        _light_uniforms(prog, scene, key)
        self._matrices(prog, scene)
        vao = self._vertex_arrays(prog, scene, key, owned, indexed=False)
        n = scene.mesh.vertex_count
        out = self.ctx.buffer(reserve=n * (14 + 2 * len(key.texgens)) * 4)
        owned.append(out)
        self._tf_fbo.use()
        times = []
        for k in range(repeat + 1):
            t0 = time.perf_counter()
            vao.transform(out, mode=moderngl.POINTS, vertices=n)
            self.ctx.finish()
            if k:  # the first pass warms the driver
                times.append(time.perf_counter() - t0)
        return times

    def _trivial(self) -> Any:
        if self._trivial_prog is None:
            self._trivial_prog = self.ctx.program(
                vertex_shader="#version 330 core\nuniform mat4 u_mvp; in vec3 in_position;\n"
                "void main() { gl_Position = u_mvp * vec4(in_position, 1.0); }\n",
                fragment_shader="#version 330 core\nout vec4 o; void main() { o = vec4(1.0); }\n",
            )
        return self._trivial_prog

    def _buffer(self, owned: list[Any], data: NDArray[Any], dtype: Any = np.float32) -> Any:
        with np.errstate(over="ignore"):  # beyond float32 is inf, as the GPU would take it
            buf = self.ctx.buffer(np.ascontiguousarray(data, dtype=dtype).tobytes())
        owned.append(buf)
        return buf

    def _matrices(self, prog: Any, scene: Scene) -> None:
        view = scene.camera.view
        _write(prog, "u_modelview", _mat(view))
        _write(prog, "u_projection", _mat(scene.camera.projection))
        _write(prog, "u_normal_matrix", _mat(np.linalg.inv(view[:3, :3]).T))

    def _textures(
        self,
        prog: Any,
        scene: Scene,
        key: ShaderKey,
        owned: list[Any],
        uploaded: dict[int, Any] | None = None,
    ) -> None:
        import moderngl

        fast = scene.accuracy == "fast"
        for unit, tk in enumerate(key.textures):
            tex = scene.textures[tk.index]
            gl_tex = uploaded.get(id(tex)) if uploaded is not None else None
            if gl_tex is None:
                gl_tex = self.ctx.texture((tex.width, tex.height), 4, tex.texels.tobytes())
                owned.append(gl_tex)
                if uploaded is not None:
                    uploaded[id(tex)] = gl_tex
            if fast and tk.filter == "linear":
                gl_tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
            else:
                gl_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            # hardware accuracy fetches texels itself; fast uses the sampler (mirror: the shader
            # folds the coordinate onto a clamped sampler, see shadergen._sample_function)
            gl_tex.repeat_x = gl_tex.repeat_y = fast and tk.wrap == "repeat"
            gl_tex.use(unit)
            _set(prog, f"u_tex{tk.index}", unit)

    def _draw(
        self,
        scene: Scene,
        vao: Any,
        n_images: int,
        owned: list[Any],
        timings: dict[str, float] | None = None,
        render: Callable[[], None] | None = None,
    ) -> list[NDArray[np.uint8]]:
        """One pass into `n_images` RGBA8 targets: the whole index buffer of `vao`, or what
        `render` draws (the batches of a scene with glTF material inputs), then readback."""
        import moderngl

        w, h = scene.image.width, scene.image.height
        bg = tuple(c / 255.0 for c in scene.image.background)
        fbo = self._begin_pass(scene, n_images, "f1", bg, owned)
        t0 = time.perf_counter()
        if render is None:
            vao.render(moderngl.TRIANGLES)
        else:
            render()
        self.ctx.finish()
        t1 = time.perf_counter()
        out = []
        for k in range(n_images):
            raw = fbo.read(viewport=(0, 0, w, h), components=4, attachment=k, dtype="f1")
            # GL rows run bottom-up: a reversed, read-only view, so that the GL thread copies
            # nothing; encode_png packs it off that thread, where it also costs less than
            # OpenImageIO's own handling of the view
            out.append(np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 4)[::-1])
        if timings is not None:
            timings["raster"] = timings.get("raster", 0.0) + (t1 - t0) * 1e3
            timings["readback"] = timings.get("readback", 0.0) + (time.perf_counter() - t1) * 1e3
        return out

    def _framebuffer(self, w: int, h: int, targets: int, dtype: str, owned: list[Any]) -> Any:
        """Render targets kept between renders while they fit TARGET_CACHE_BYTES (least
        recently used dropped first): allocating and first touching them cost about 0.25 ms
        of a 10-12 ms standard render at 512x512 and 6 ms of 116 ms at 2048x2048 (bench
        render's machine, alternating runs). Larger sets are per-render objects, released
        with the render."""
        ident = (w, h, targets, dtype)
        kept = self._targets.get(ident)
        if kept is not None:
            self._targets.move_to_end(ident)
            return kept[0]
        colour = [self.ctx.renderbuffer((w, h), 4, dtype=dtype) for _ in range(targets)]
        depth = self.ctx.depth_renderbuffer((w, h))
        fbo = self.ctx.framebuffer(color_attachments=colour, depth_attachment=depth)
        size = w * h * (targets * (4 if dtype == "f1" else 16) + 4)
        if size > TARGET_CACHE_BYTES:
            owned.extend([*colour, depth, fbo])
            return fbo
        self._targets[ident] = (fbo, colour, depth, size)
        while sum(k[3] for k in self._targets.values()) > TARGET_CACHE_BYTES:
            self._targets.popitem(last=False)  # released by this render's ctx.gc()
        return fbo

    def _begin_pass(
        self, scene: Scene, targets: int, dtype: str, clear: tuple[float, ...], owned: list[Any]
    ) -> Any:
        """A framebuffer of `targets` colour attachments and depth, bound and cleared, with the
        scene's depth test (less) and culling (counter-clockwise front faces)."""
        import moderngl

        w, h = scene.image.width, scene.image.height
        fbo = self._framebuffer(w, h, targets, dtype, owned)
        fbo.use()
        self.ctx.viewport = (0, 0, w, h)
        fbo.clear(*clear, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.depth_func = "<"
        self._cull(scene.image.cull)
        return fbo

    def _cull(self, mode: str) -> None:
        import moderngl

        if mode == "none":
            self.ctx.disable(moderngl.CULL_FACE)
        else:
            self.ctx.enable(moderngl.CULL_FACE)
            self.ctx.front_face = "ccw"
            self.ctx.cull_face = mode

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
        elements = [
            (mode, self._buffer(owned, arr, np.uint32))
            for mode, arr in ((moderngl.LINES, mesh.lines), (moderngl.POINTS, mesh.points))
            if arr is not None and arr.size
        ]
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
                    vao_for(prog, ibo).render(moderngl.TRIANGLES)
                    continue
                if batch.alpha == "mask":
                    _set(prog, "u_alpha_cutoff", batch.cutoff)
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
                    vao_for(prog, ibo).render(
                        moderngl.TRIANGLES,
                        vertices=3 * batch.triangle_count,
                        first=3 * batch.first_triangle,
                    )
                self.ctx.disable(moderngl.BLEND)
            if elements:
                # glTF points and lines: one pixel wide, lit like the triangles
                prog = self.cache.get(key, "draw")
                setup(prog, scene, key)
                for mode, index in elements:
                    vao_for(prog, index).render(mode)

        return render

    def _vertex_arrays(
        self, prog: Any, scene: Scene, key: ShaderKey, owned: list[Any], indexed: bool
    ) -> Any:
        content = self._attributes(scene, owned)(prog)
        ibo = self._buffer(owned, scene.mesh.indices, np.uint32) if indexed else None
        vao = self.ctx.vertex_array(prog, content, index_buffer=ibo, index_element_size=4)
        owned.append(vao)
        return vao

    def _attributes(
        self, scene: Scene, owned: list[Any]
    ) -> Callable[[Any], list[tuple[Any, str, str]]]:
        """A program's vertex attributes from the mesh, each buffer made once however many
        programs read it (a scene's batches)."""
        mesh = scene.mesh
        made: dict[str, Any] = {}

        def content(prog: Any) -> list[tuple[Any, str, str]]:
            wanted = [
                n
                for n in ("in_position", "in_normal", "in_color0", "in_color1", "in_uv0", "in_uv1")
                if prog.get(n, None) is not None
            ]
            out = []
            for name in wanted:
                if name not in made:
                    if name in ("in_color0", "in_color1"):
                        vc = vertex_colours(scene)
                        made["in_color0"] = (self._buffer(owned, vc[0]), "4f")
                        made["in_color1"] = (self._buffer(owned, vc[1]), "4f")
                    else:
                        arr = {
                            "in_position": mesh.positions,
                            "in_normal": mesh.normals,
                            "in_uv0": mesh.uv0,
                            "in_uv1": mesh.uv1,
                        }[name]
                        fmt = "2f" if name.startswith("in_uv") else "3f"
                        made[name] = None if arr is None else (self._buffer(owned, arr), fmt)
                if made[name] is not None:
                    buf, fmt = made[name]
                    out.append((buf, fmt, name))
            return out

        return content

    def _capture(
        self, scene: Scene, key: ShaderKey, timings: dict[str, float], owned: list[Any]
    ) -> VertexResult:
        """Transform feedback of the vertex stage: the GPU's own per-vertex values."""
        import moderngl

        ckey = shadergen.make_key(scene, uber=key.uber, capture=True)
        prog = self.cache.get(ckey, "capture")
        _light_uniforms(prog, scene, ckey)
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
            uploaded: dict[int, Any] = {}

            def setup(prog: Any, view: Scene, bkey: ShaderKey) -> None:
                _light_uniforms(prog, view, bkey)
                self._matrices(prog, view)
                self._konst(prog, view)
                self._textures(prog, view, bkey, owned, uploaded)

            render = self._passes(scene, key, setup, self._attributes(scene, owned), owned)
            pixels = self._draw(scene, None, len(key.images), owned, timings, render)
            images = dict(zip(key.images, pixels, strict=True))
        return Frame(images, vertices, key, timings)

    def _konst(self, prog: Any, scene: Scene) -> None:
        for s, stage in enumerate(scene.stages):
            _set(prog, f"u_konst{s}", tuple(c / 255.0 for c in stage.konst))

    def _render_reference(
        self,
        scene: Scene,
        key: ShaderKey,
        capture: bool,
        timings: dict[str, float],
        owned: list[Any],
    ) -> Frame:
        t0 = time.perf_counter()
        result = gx.evaluate(scene, detail=scene.outputs.vertex_detail)
        timings["lighting"] = (time.perf_counter() - t0) * 1e3
        images: dict[str, NDArray[np.uint8]] = {}
        if key.images and scene.lighting_rate == "pixel":
            images = self._reference_pixel(scene, key, timings, owned)
        elif key.images:
            uploaded: dict[int, Any] = {}
            made = [
                (self._buffer(owned, scene.mesh.positions), "3f", "in_position"),
                (self._buffer(owned, result.pair(0)), "4f", "in_pair0"),
                (self._buffer(owned, result.pair(1)), "4f", "in_pair1"),
            ] + [
                (self._buffer(owned, st), "2f", f"in_tc{k}")
                for k, st in enumerate(result.texcoords)
            ]

            def setup(prog: Any, view: Scene, bkey: ShaderKey) -> None:
                self._matrices(prog, view)
                self._konst(prog, view)
                self._textures(prog, view, bkey, owned, uploaded)

            def reads(prog: Any) -> list[tuple[Any, str, str]]:
                return [c for c in made if prog.get(c[2], None) is not None]

            render = self._passes(scene, key, setup, reads, owned)
            pixels = self._draw(scene, None, len(key.images), owned, timings, render)
            images = dict(zip(key.images, pixels, strict=True))
        return Frame(images, result if capture else None, key, timings)

    def _reference_pixel(
        self, scene: Scene, key: ShaderKey, timings: dict[str, float], owned: list[Any]
    ) -> dict[str, NDArray[np.uint8]]:
        """Reference accuracy at the pixel rate: the GPU rasterises eye-space position, normal,
        vertex colours and uvs into float32 targets; the CPU reference then evaluates sections
        3-8 in float64 at every covered pixel."""
        import moderngl

        mesh = scene.mesh
        # only the targets this mesh fills: a mesh without colours or uvs needs 2 of the 5
        # float32 targets (at 4096x4096 each is 256 MiB)
        layout: tuple[str, ...] = ("position", "normal")
        if mesh.colors0 is not None or mesh.colors1 is not None:
            layout += ("color0", "color1")
        if mesh.uv0 is not None or mesh.uv1 is not None:
            layout += ("uv",)
        if scene.batches:
            layout += ("batch",)  # which batch's textures and alpha mode shade the pixel
        prog = self._gbuffer_program(layout)
        self._matrices(prog, scene)
        vc0, vc1 = vertex_colours(scene)
        zeros2 = np.zeros((mesh.vertex_count, 2))
        batch_of = np.full(mesh.vertex_count, -1.0)  # -1: no batch (points, lines)
        for b, batch in enumerate(scene.batches):
            batch_of[batch.first_vertex : batch.first_vertex + batch.vertex_count] = b
        arrays = {
            "in_position": (mesh.positions, "3f"),
            "in_normal": (mesh.normals, "3f"),
            "in_color0": (vc0, "4f"),
            "in_color1": (vc1, "4f"),
            "in_uv0": (mesh.uv0 if mesh.uv0 is not None else zeros2, "2f"),
            "in_uv1": (mesh.uv1 if mesh.uv1 is not None else zeros2, "2f"),
            "in_batch": (batch_of, "1f"),
        }
        content = [  # the attributes the layout's program reads
            (self._buffer(owned, arr), fmt, name)
            for name, (arr, fmt) in arrays.items()
            if prog.get(name, None) is not None
        ]
        w, h = scene.image.width, scene.image.height
        fbo = self._begin_pass(scene, len(layout), "f4", (0.0, 0.0, 0.0, 0.0), owned)
        t0 = time.perf_counter()
        if mesh.triangle_count:
            ibo = self._buffer(owned, mesh.indices, np.uint32)
            vao = self.ctx.vertex_array(prog, content, index_buffer=ibo, index_element_size=4)
            owned.append(vao)
            if scene.batches:
                # the nearest surface of every batch, each culled as its material says; a
                # BLEND batch is shaded opaque here (the g-buffer keeps one surface a pixel)
                for batch in draw_order(scene):
                    self._cull(batch.cull)
                    if batch.triangle_count:
                        vao.render(
                            moderngl.TRIANGLES,
                            vertices=3 * batch.triangle_count,
                            first=3 * batch.first_triangle,
                        )
            else:
                vao.render(moderngl.TRIANGLES)
        for mode, arr in ((moderngl.LINES, mesh.lines), (moderngl.POINTS, mesh.points)):
            if arr is not None and arr.size:  # glTF points and lines, after the triangles
                index = self._buffer(owned, arr, np.uint32)
                elements = self.ctx.vertex_array(
                    prog, content, index_buffer=index, index_element_size=4
                )
                owned.append(elements)
                elements.render(mode)
        self.ctx.finish()
        timings["raster"] = (time.perf_counter() - t0) * 1e3
        timings["readback"] = 0.0
        bg = np.asarray(scene.image.background, dtype=np.uint8)
        out = {name: np.empty((h, w, 4), dtype=np.uint8) for name in key.images}
        for img in out.values():
            img[:] = bg
        # Bands of rows, read back and evaluated one at a time: every pixel is evaluated on
        # its own, so the images are the same for any band height, while the float64 working
        # set stays near REFERENCE_BAND_PIXELS whatever the image size (a 4096x4096 frame
        # peaked at 6.3 GB evaluated whole).
        band = max(1, REFERENCE_BAND_PIXELS // w)
        for y0 in range(0, h, band):  # GL rows run bottom-up
            rows = min(band, h - y0)
            t_read = time.perf_counter()
            g = {
                name: np.frombuffer(
                    fbo.read(viewport=(0, y0, w, rows), components=4, attachment=k, dtype="f4"),
                    dtype=np.float32,
                )
                .reshape(rows, w, 4)[::-1]
                .astype(np.float64)
                for k, name in enumerate(layout)
            }
            t1 = time.perf_counter()
            timings["readback"] += (t1 - t_read) * 1e3
            covered = g["position"][:, :, 3] > 0.5
            if covered.any():
                n = int(covered.sum())
                pos = g["position"][covered][:, :3]
                nor = normalize_rows(g["normal"][covered][:, :3])
                white = np.full((n, 4), 255.0)  # semantics.md section 2: no colours, white
                vcols = (
                    (np.floor(g["color0"][covered] + 0.5), np.floor(g["color1"][covered] + 0.5))
                    if "color0" in g
                    else (white, white)
                )
                uvs = g["uv"][covered] if "uv" in g else np.zeros((n, 4))
                uv = (uvs[:, :2], uvs[:, 2:4])
                top = h - y0 - rows  # the band's first row, counted from the image's top
                if not scene.batches:
                    res = gx.evaluate_points(scene, pos, nor, vcols, uv)
                    rgba = _shade_points(scene, res)
                    for name, img in out.items():
                        img[top : top + rows][covered] = rgba[name]
                    continue
                ids = np.floor(g["batch"][covered][:, 0] + 0.5).astype(np.int64)
                for b in np.unique(ids):
                    chosen = scene.batches[int(b)] if b >= 0 else None
                    view = batch_scene(scene, chosen) if chosen else replace(scene, batches=())
                    sel = ids == b
                    res = gx.evaluate_points(
                        view,
                        pos[sel],
                        nor[sel],
                        (vcols[0][sel], vcols[1][sel]),
                        (uv[0][sel], uv[1][sel]),
                    )
                    rgba = _shade_points(view, res)
                    keep = np.ones(int(sel.sum()), dtype=bool)
                    if chosen is not None and chosen.alpha == "mask":
                        # MASK: below the cutoff the pixel shows the background (the g-buffer
                        # holds the nearest surface only, not what lies behind it)
                        keep = rgba["final"][:, 3] / 255.0 >= chosen.cutoff
                    where = np.zeros_like(covered)
                    idx = np.flatnonzero(covered)[sel][keep]
                    where.reshape(-1)[idx] = True
                    for name, img in out.items():
                        img[top : top + rows][where] = rgba[name][keep]
            timings["lighting"] = timings.get("lighting", 0.0) + (time.perf_counter() - t1) * 1e3
        return out

    def _gbuffer_program(self, layout: tuple[str, ...]) -> Any:
        prog = self._gbuffer.get(layout)
        if prog is None:
            prog = self._gbuffer[layout] = self.ctx.program(
                vertex_shader=GBUFFER_VS, fragment_shader=gbuffer_fs(layout)
            )
        return prog


GBUFFER_VS = """#version 330 core
uniform mat4 u_modelview; uniform mat3 u_normal_matrix; uniform mat4 u_projection;
in vec3 in_position; in vec3 in_normal; in vec4 in_color0; in vec4 in_color1; in vec2 in_uv0; in vec2 in_uv1;
in float in_batch;
out vec3 v_position; out vec3 v_normal; out vec4 v_color0; out vec4 v_color1; out vec4 v_uv;
flat out float v_batch;
void main() {
    vec4 eye = u_modelview * vec4(in_position, 1.0);
    gl_Position = u_projection * eye;
    vec3 n = u_normal_matrix * in_normal; float nn = dot(n, n);
    v_position = eye.xyz; v_normal = nn < 1e-24 ? vec3(0.0) : n * inversesqrt(nn);
    v_color0 = in_color0; v_color1 = in_color1; v_uv = vec4(in_uv0, in_uv1); v_batch = in_batch;
}
"""

GBUFFER_OUTPUTS = {
    "position": "vec4(v_position, 1.0)",  # w: coverage
    "normal": "vec4(v_normal, 0.0)",
    "color0": "v_color0",
    "color1": "v_color1",
    "uv": "v_uv",
    "batch": "vec4(v_batch, 0.0, 0.0, 1.0)",
}


def gbuffer_fs(layout: tuple[str, ...]) -> str:
    """The reference pixel path's fragment shader: one float32 target per name in `layout`."""
    lines = [
        "#version 330 core",
        "in vec3 v_position; in vec3 v_normal; in vec4 v_color0; in vec4 v_color1; in vec4 v_uv;",
        "flat in float v_batch;",
    ]
    lines += [f"layout(location = {k}) out vec4 o_{n};" for k, n in enumerate(layout)]
    lines.append("void main() {")
    lines += [f"    o_{n} = {GBUFFER_OUTPUTS[n]};" for n in layout]
    lines.append("}")
    return "\n".join(lines) + "\n"


def _shade_points(scene: Scene, res: VertexResult) -> dict[str, NDArray[np.uint8]]:
    """Sections 7-8 on the CPU for evaluated points (reference accuracy, pixel rate)."""
    n = res.position_eye.shape[0]
    pairs = (res.pair(0) / 255.0, res.pair(1) / 255.0)
    sampled: list[NDArray[np.float64] | None] = []
    for stage in scene.stages:
        if stage.texture is None or stage.texgen is None:
            sampled.append(None)
        else:
            sampled.append(
                sample(scene.textures[stage.texture], res.texcoords[stage.texgen], False) / 255.0
            )
    final = combine(scene.stages, pairs, sampled, hardware=True)

    def u8(x: NDArray[np.float64]) -> NDArray[np.uint8]:
        return np.clip(np.floor(x * 255.0 + 0.5), 0, 255).astype(np.uint8)

    one = np.ones((n, 1))
    tc0 = res.texcoords[0] if res.texcoords else np.zeros((n, 2))
    texel0 = (
        sampled[0]
        if sampled and sampled[0] is not None
        else np.concatenate([np.zeros((n, 3)), one], 1)
    )
    return {
        "final": u8(final),
        "color0": u8(np.concatenate([pairs[0][:, :3], one], 1)),
        "alpha0": u8(np.concatenate([np.repeat(pairs[0][:, 3:4], 3, 1), one], 1)),
        "color1": u8(np.concatenate([pairs[1][:, :3], one], 1)),
        "alpha1": u8(np.concatenate([np.repeat(pairs[1][:, 3:4], 3, 1), one], 1)),
        "texcoord0": u8(np.concatenate([tc0, np.zeros((n, 1)), one], 1)),
        "texel0": u8(texel0),
    }


def _attach_detail(gpu: VertexResult, cpu: VertexResult) -> None:
    """Per-light detail comes from the CPU reference (the GPU captures channel outputs only)."""
    for name in CHANNELS:
        gpu.channels[name].sum = cpu.channels[name].sum
        gpu.channels[name].lights = cpu.channels[name].lights


def probe_frame(renderer: GLRenderer) -> None:
    """Draw and read back a 1x1 frame: proof that the context renders (readiness)."""
    with renderer._per_render() as owned:
        _probe(renderer, owned)


def _probe(renderer: GLRenderer, owned: list[Any]) -> None:
    import moderngl

    ctx = renderer.ctx
    prog = renderer._trivial()
    vbo = ctx.buffer(np.array([[-1, -1, 0], [3, -1, 0], [-1, 3, 0]], dtype="f4").tobytes())
    rb = ctx.renderbuffer((1, 1), 4)
    fbo = ctx.framebuffer(color_attachments=[rb])
    vao = ctx.vertex_array(prog, [(vbo, "3f", "in_position")])
    owned += [vbo, rb, fbo, vao]
    _write(prog, "u_mvp", np.eye(4, dtype=np.float32))
    fbo.use()
    ctx.viewport = (0, 0, 1, 1)
    fbo.clear(0.0, 0.0, 0.0, 0.0)
    ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
    vao.render(moderngl.TRIANGLES)
    pixel = fbo.read(viewport=(0, 0, 1, 1), components=4)
    if pixel != b"\xff\xff\xff\xff":
        raise RuntimeError(f"the GL test frame came back as {pixel!r}, not white")


__all__ = ["Frame", "GLRenderer", "eye_space", "probe_frame"]
