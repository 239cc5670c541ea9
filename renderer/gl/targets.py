"""Render targets: framebuffers kept between renders within a byte budget, and each pass's
set-up (depth test, culling)."""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

from renderer.scene import Scene

# render targets kept between renders, in bytes (colour and depth): a 2048x2048 frame of one
# image, or a few 512x512 sets, fit; larger frames are allocated per render
TARGET_CACHE_BYTES = 32 << 20


class Targets:
    """The render targets a renderer keeps, and the set-up of a pass into them."""

    ctx: Any
    _targets: OrderedDict[tuple[int, int, int, str], tuple[Any, list[Any], Any, int]]

    def _framebuffer(
        self, w: int, h: int, targets: int, dtype: str, owned: list[Any], samples: int = 1
    ) -> Any:
        """Render targets kept between renders while they fit TARGET_CACHE_BYTES (least
        recently used dropped first): allocating and first touching them cost about 0.25 ms
        of a 10-12 ms standard render at 512x512 and 6 ms of 116 ms at 2048x2048 (bench
        render's machine, alternating runs). Larger sets are per-render objects, released
        with the render."""
        ident = (w, h, targets, dtype if samples == 1 else f"{dtype}x{samples}")
        kept = self._targets.get(ident)
        if kept is not None:
            self._targets.move_to_end(ident)
            return kept[0]
        ms = samples if samples > 1 else 0  # moderngl: 0 is single-sampled storage, 1 is not
        colour = [self.ctx.renderbuffer((w, h), 4, dtype=dtype, samples=ms) for _ in range(targets)]
        depth = self.ctx.depth_renderbuffer((w, h), samples=ms)
        fbo = self.ctx.framebuffer(color_attachments=colour, depth_attachment=depth)
        size = w * h * (targets * (4 if dtype == "f1" else 16) + 4) * samples
        if size > TARGET_CACHE_BYTES:
            owned.extend([*colour, depth, fbo])
            return fbo
        self._targets[ident] = (fbo, colour, depth, size)
        while sum(k[3] for k in self._targets.values()) > TARGET_CACHE_BYTES:
            self._targets.popitem(last=False)  # released by this render's ctx.gc()
        return fbo

    def _begin_pass(
        self,
        scene: Scene,
        targets: int,
        dtype: str,
        clear: tuple[float, ...],
        owned: list[Any],
        samples: int = 1,
    ) -> Any:
        """A framebuffer of `targets` colour attachments and depth (multisampled when `samples`
        > 1), bound and cleared, with the scene's depth test (less) and culling
        (counter-clockwise front faces)."""
        import moderngl

        w, h = scene.image.width, scene.image.height
        fbo = self._framebuffer(w, h, targets, dtype, owned, samples)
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
