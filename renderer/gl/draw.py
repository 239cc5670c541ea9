"""Drawing a scene: program from the cache, per-render buffers, transform-feedback capture of the
per-vertex values, the draw into RGBA8 attachments, readback.

Every per-render GL object is released before `render` returns (context_gc: the references are
dropped and ctx.gc() runs on the GL thread); programs and the context live as long as the
renderer. One renderer belongs to one thread.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from typing import Any

import numpy as np

from renderer import shadergen
from renderer.gl.base import Frame
from renderer.gl.context import create_context, renderer_name
from renderer.gl.maps import MapsPass, maps_alpha
from renderer.gl.outline.lines import material_ink
from renderer.gl.programs import ProgramCache, make_current
from renderer.gl.reference_pass import ReferencePass
from renderer.gl.shadows import shadowed_lights
from renderer.gl.uniforms import write_matrix
from renderer.gx.evaluate import eye_space
from renderer.scene import Scene


class GLRenderer(ReferencePass, MapsPass):
    """Owns one GL context and its program cache. Not thread-safe: use it from one thread.
    Its passes live in lit_pass and reference_pass, its targets in targets."""

    def __init__(
        self, ctx: Any | None = None, *, ubershader: bool = False, frame_budget: int | None = None
    ) -> None:
        """`frame_budget`: bytes of render targets and readback buffers kept between renders
        (None: renderer.gl.targets.TARGET_CACHE_BYTES)."""
        self.ctx = ctx if ctx is not None else create_context()
        self.frame_budget = frame_budget
        self._readbacks = OrderedDict()
        self.cache = ProgramCache(self.ctx)
        self.ubershader = ubershader
        self.renderer = renderer_name(self.ctx)
        self._gbuffer: dict[tuple[str, ...], Any] = {}
        self._targets: OrderedDict[tuple[int, int, int, str], tuple[Any, list[Any], Any, int]]
        self._targets = OrderedDict()
        self._trivial_prog: Any = None
        self._outline_progs: dict[str, Any] = {}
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
        self._readbacks.clear()
        self._outline_progs = {}
        self._trivial_prog = self._tf_fbo = self._tf_target = self._maps_prog = None
        self._shadow_prog = None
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
        finished: bool = True,
    ) -> Frame:
        """Images (and the per-vertex values, when the scene asks for them) of one scene;
        `finished=False` leaves the scene's finish (pixel art, the silhouette outline) to the
        caller (`finish_frame`), so that a service's GL thread only draws."""
        want = scene.outputs.images if images is None else images
        capture = scene.outputs.vertices if capture is None else capture
        uber = self.ubershader if ubershader is None else ubershader
        # the ubershader has no shadow code: a shadowed scene gets its own program
        shadowed = bool(shadowed_lights(scene)) and bool(want)
        uber = uber and scene.accuracy != "reference" and not shadowed
        key = shadergen.make_key(scene, want, uber=uber)
        timings: dict[str, float] = {}
        with self._per_render() as owned:
            self._ink_seeds = None
            try:
                if shadowed:
                    t0 = time.perf_counter()
                    self._shadow_maps = self._draw_shadow_maps(scene, owned)
                    timings["shadows"] = (time.perf_counter() - t0) * 1e3
                if scene.accuracy == "reference":
                    frame = self._render_reference(scene, key, capture, timings, owned)
                else:
                    frame = self._render_gpu(scene, key, capture, timings, owned)
            finally:
                self._shadow_maps = None
            if self._ink_seeds is not None and "final" in frame.images:
                # outline.color material: each ink pixel its seed's lit colour, darkened
                frame.images["final"] = material_ink(frame.images["final"], self._ink_seeds)
                self._ink_seeds = None
            ring = scene.finish is not None and scene.finish.silhouette is not None
            if ring and scene.image.background[3] != 0:
                frame.coverage = self._coverage(scene, owned)
            if scene.sheet is not None and scene.sheet.maps:
                k = scene.finish.downscale if scene.finish is not None else 1
                size = (scene.image.width // k, scene.image.height // k)
                frame.maps = self._maps(scene, owned, size)
        return finish_frame(frame, scene) if finished else frame


def finish_frame(frame: Frame, scene: Scene, palette: bool = True) -> Frame:
    """The scene's finish applied to a drawn frame: pixel art, the silhouette outline
    (renderer.finish); CPU work on the images alone, no GL. `palette=False`: a counted
    palette is left for finish_frames to take over every frame."""
    if scene.finish is not None:
        from renderer import finish

        frame.images = finish.apply(
            frame.images, scene.finish, palette=palette, coverage=frame.coverage
        )
    if frame.maps:
        frame.maps = maps_alpha(frame.maps, frame.images["final"])
    return frame


def finish_frames(frames: list[Frame], scenes: list[Scene]) -> list[Frame]:
    """Every frame of a request finished, a counted palette (pixel_art.palette: N) taken once
    over all their final images (renderer.finish.sheet_palette); one frame as finish_frame."""
    f0 = scenes[0].finish if scenes else None
    if len(frames) < 2 or f0 is None or not f0.palette or f0.fixed_palette:
        return [finish_frame(f, s) for f, s in zip(frames, scenes, strict=True)]
    from renderer import finish

    done = [finish_frame(f, s, palette=False) for f, s in zip(frames, scenes, strict=True)]
    finals = finish.sheet_palette([f.images["final"] for f in done], f0.palette)
    for f, final in zip(done, finals, strict=True):
        f.images["final"] = final
    return done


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
    write_matrix(prog, "u_mvp", np.eye(4, dtype=np.float32))
    fbo.use()
    ctx.viewport = (0, 0, 1, 1)
    fbo.clear(0.0, 0.0, 0.0, 0.0)
    ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
    vao.render(moderngl.TRIANGLES)
    pixel = fbo.read(viewport=(0, 0, 1, 1), components=4)
    if pixel != b"\xff\xff\xff\xff":
        raise RuntimeError(f"the GL test frame came back as {pixel!r}, not white")


__all__ = ["Frame", "GLRenderer", "eye_space", "finish_frame", "finish_frames", "probe_frame"]
