"""What every pass of a renderer shares: the frame it answers, the per-render object policy,
buffers, matrices, textures, vertex attributes, and one pass into RGBA8 targets with readback."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer import shadergen
from renderer.gl import released
from renderer.gl.programs import ProgramCache, make_current
from renderer.gl.targets import Targets
from renderer.gl.uniforms import mat32, set_uniform, write_matrix
from renderer.gx.evaluate import VertexResult, vertex_colours
from renderer.mesh import as_float32
from renderer.scene import Batch, Scene
from renderer.shadergen import ShaderKey

SRGB8_ALPHA8 = 0x8C43  # GL's sRGB texture format: decoded to linear by the sampler
MIPMAPPED = frozenset({0x2700, 0x2701, 0x2702, 0x2703})  # the four *_MIPMAP_* minFilters


@dataclass
class Frame:
    images: dict[str, NDArray[np.uint8]]  # name -> (H, W, 4), row 0 at the top; read-only
    vertices: VertexResult | None
    key: ShaderKey
    timings_ms: dict[str, float] = field(default_factory=dict)
    # sheet.maps: the frame's normal (RGBA8) and depth (16-bit) images at the answer's size
    maps: dict[str, NDArray[Any]] = field(default_factory=dict)
    # the silhouette ring on a background that is not transparent: the pixels the mesh covers
    coverage: NDArray[np.bool_] | None = None


class RendererBase(Targets):
    """The state and helpers of GLRenderer that its passes (lit_pass, reference_pass) use."""

    cache: ProgramCache
    ubershader: bool
    _tf_fbo: Any
    _trivial_prog: Any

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

    def _trivial(self) -> Any:
        if self._trivial_prog is None:
            self._trivial_prog = self.ctx.program(
                vertex_shader="#version 330 core\nuniform mat4 u_mvp; in vec3 in_position;\n"
                "void main() { gl_Position = u_mvp * vec4(in_position, 1.0); }\n",
                fragment_shader="#version 330 core\nout vec4 o; void main() { o = vec4(1.0); }\n",
            )
        return self._trivial_prog

    def _buffer(self, owned: list[Any], data: NDArray[Any], dtype: Any = np.float32) -> Any:
        """A per-render GL buffer of `data` as `dtype`: uploaded from the packed array itself
        (moderngl reads the buffer protocol; a bytes copy first cost 21 ms for a 1M-vertex
        knot's 24 MB of indices). A mesh's float64 positions and normals are converted once a
        mesh (renderer.mesh.as_float32)."""
        packed = as_float32(data) if dtype is np.float32 else np.ascontiguousarray(data, dtype)
        buf = self.ctx.buffer(packed)
        owned.append(buf)
        return buf

    def _matrices(self, prog: Any, scene: Scene) -> None:
        view = scene.camera.view
        write_matrix(prog, "u_modelview", mat32(view))
        write_matrix(prog, "u_projection", mat32(scene.camera.projection))
        write_matrix(prog, "u_normal_matrix", mat32(np.linalg.inv(view[:3, :3]).T))

    # a request's frames share their texture uploads (textures_kept): a sheet of a textured
    # model uploaded and mipmapped its base colour again for every frame (0.36-0.49 s of a
    # 1.05 s Fox sheet)
    _kept_uploads: dict[tuple[Any, ...], Any] | None = None
    _kept_owned: list[Any] | None = None

    @contextmanager
    def textures_kept(self) -> Iterator[None]:
        """Within the block, every render's textures are uploaded once (by texels) and kept
        until the block ends, on this (the GL) thread."""
        self._kept_uploads, self._kept_owned = {}, []
        try:
            yield
        finally:
            self._kept_uploads = self._kept_owned = None
            make_current(self.ctx)
            self.ctx.gc()

    def _textures(
        self,
        prog: Any,
        scene: Scene,
        key: ShaderKey,
        owned: list[Any],
        uploaded: dict[tuple[Any, ...], Any] | None = None,
    ) -> None:
        """Binds the key's textures. A texture's texels are uploaded once a render, whatever
        samplers use them (the batches of one image with several filters or wraps, or OPAQUE
        and BLEND materials, share the upload); its sampler state is set at each use. Only two
        units of one draw that want one image with different states get a copy each."""
        import moderngl

        fast = scene.accuracy == "fast"
        if self._kept_uploads is not None and self._kept_owned is not None:
            uploaded, owned = self._kept_uploads, self._kept_owned
        states: dict[int, tuple[Any, ...]] = {}  # GL texture -> the state this draw set
        for unit, tk in enumerate(key.textures):
            tex = scene.textures[tk.index]
            srgb = tex.min_filter is not None
            ws, wt = shadergen.wraps(tk)
            if srgb:
                mag = moderngl.LINEAR if tk.filter.startswith("linear") else moderngl.NEAREST
                state: tuple[Any, ...] = ((tex.min_filter, mag), ws == "repeat", wt == "repeat")
            else:
                linear = fast and tk.filter == "linear"
                filt = (moderngl.LINEAR, moderngl.LINEAR) if linear else (moderngl.NEAREST,) * 2
                # hardware accuracy fetches texels itself; fast uses the sampler (mirror: the
                # shader folds the coordinate onto a clamped sampler, see
                # shadergen._sample_function)
                state = (filt, fast and ws == "repeat", fast and wt == "repeat")
            slot: tuple[Any, ...] = (id(tex.texels), srgb)
            gl_tex = uploaded.get(slot) if uploaded is not None else None
            if gl_tex is not None and states.get(id(gl_tex), state) != state:
                slot = (*slot, state)  # this draw binds it with another state already
                gl_tex = uploaded.get(slot) if uploaded is not None else None
            if gl_tex is None:
                gl_tex = self.ctx.texture(
                    (tex.width, tex.height),
                    4,
                    tex.texels.tobytes(),
                    # a glTF material texture: decoded from sRGB by the sampler, before it
                    # filters and mipmaps (shadergen.SRGB_ENCODE encodes the result again)
                    internal_format=SRGB8_ALPHA8 if srgb else None,
                )
                owned.append(gl_tex)
                if uploaded is not None:
                    uploaded[slot] = gl_tex
            if srgb and tex.min_filter in MIPMAPPED and gl_tex.extra is None:
                gl_tex.build_mipmaps()  # once, for the first sampler that filters by them
                gl_tex.extra = "mipmapped"
            states[id(gl_tex)] = state
            gl_tex.filter = state[0]
            gl_tex.repeat_x, gl_tex.repeat_y = state[1], state[2]
            gl_tex.use(unit)
            set_uniform(prog, f"u_tex{tk.index}", unit)

    def _konst(self, prog: Any, scene: Scene) -> None:
        for s, stage in enumerate(scene.stages):
            set_uniform(prog, f"u_konst{s}", tuple(c / 255.0 for c in stage.konst))

    def _draw(
        self,
        scene: Scene,
        vao: Any,
        n_images: int,
        owned: list[Any],
        timings: dict[str, float] | None = None,
        render: Callable[[], None] | None = None,
        samples: int = 1,
    ) -> list[NDArray[np.uint8]]:
        """One pass into `n_images` RGBA8 targets: the whole index buffer of `vao`, or what
        `render` draws (the batches of a scene with glTF material inputs), then readback. With
        `samples` > 1 (one image only) it draws multisampled and resolves before reading."""
        import moderngl

        w, h = scene.image.width, scene.image.height
        bg = tuple(c / 255.0 for c in scene.image.background)
        samples = min(samples, self.ctx.max_samples)  # llvmpipe offers 4
        t_targets = time.perf_counter()
        fbo = self._begin_pass(scene, n_images, "f1", bg, owned, samples)
        t0 = time.perf_counter()
        if render is None:
            released.draw(vao, moderngl.TRIANGLES)
        else:
            render()
        if samples > 1:
            # the resolve averages each pixel's samples: only coverage at edges blends, the
            # fragment's (exact) colour is the same in every sample it covers
            resolved = self._framebuffer(w, h, n_images, "f1", owned)
            self.ctx.copy_framebuffer(resolved, fbo)
            fbo = resolved
        released.finish(self.ctx)
        t1 = time.perf_counter()
        out = []
        for k in range(n_images):
            buf = self._readback_buffer(w * h * 4)
            released.read_rgba8(self.ctx, fbo, buf, w, h, k)
            # GL rows run bottom-up: a reversed, read-only view, so that the GL thread copies
            # nothing; the encoder packs it off that thread. The buffer is reused once no
            # image views it any more (Targets._readback_buffer)
            view = buf.reshape(h, w, 4)[::-1]
            view.flags.writeable = False
            out.append(view)
        if timings is not None:
            # making (or finding) and clearing the targets: not a Server-Timing stage
            timings["targets"] = timings.get("targets", 0.0) + (t0 - t_targets) * 1e3
            timings["raster"] = timings.get("raster", 0.0) + (t1 - t0) * 1e3
            timings["readback"] = timings.get("readback", 0.0) + (time.perf_counter() - t1) * 1e3
        return out

    def _surfaces(self, vao: Any, scene: Scene, batches: Iterable[Batch] | None = None) -> None:
        """The mesh's triangles with one program: batch by batch, each culled as its material
        says (`batches`: their order; default the scene's), or whole with the scene's culling."""
        import moderngl

        if not scene.batches:
            self._cull(scene.image.cull)
            released.draw(vao, moderngl.TRIANGLES)
            return
        for batch in scene.batches if batches is None else batches:
            self._cull(batch.cull)
            if batch.triangle_count:
                released.draw(
                    vao,
                    moderngl.TRIANGLES,
                    vertices=3 * batch.triangle_count,
                    first=3 * batch.first_triangle,
                )

    def _image_passes(self, scene: Scene, key: ShaderKey) -> list[tuple[ShaderKey, int]]:
        """The passes that draw a key's images, each with its sample count: with
        image.samples > 1 the final image is drawn multisampled on its own, and the debug
        images single-sampled (anti-aliasing blends the final image's edges only); an outline
        likewise draws into the final image's own pass."""
        samples = scene.image.samples
        if (samples <= 1 and scene.outline is None) or "final" not in key.images:
            return [(key, 1)]
        rest = tuple(i for i in key.images if i != "final")
        if not rest:
            return [(key, samples)]
        return [
            (shadergen.make_key(scene, ("final",), uber=key.uber), samples),
            (shadergen.make_key(scene, rest, uber=key.uber), 1),
        ]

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
