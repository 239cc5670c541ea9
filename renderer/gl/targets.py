"""Render targets and readback buffers: kept between renders within a byte budget (the frame
budget), and each pass's set-up (depth test, culling)."""

from __future__ import annotations

import sys
from collections import OrderedDict
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.scene import Scene

# render targets and readback buffers kept between renders, in bytes: a 2048x2048 frame of one
# image, or a few 512x512 sets, fit; larger frames are allocated per render unless the
# renderer is given a larger budget (TOONLIT_FRAME_CACHE_BYTES; a 4096x4096 final image needs
# 192 MiB: 64 of colour, 64 of depth, 64 of readback)
TARGET_CACHE_BYTES = 32 << 20
# a readback buffer nobody else holds: the keeping list's reference, the loop's, getrefcount's
_FREE_REFS = 3


class Targets:
    """The render targets and readback buffers a renderer keeps, and the set-up of a pass
    into them."""

    ctx: Any
    _targets: OrderedDict[tuple[int, int, int, str], tuple[Any, list[Any], Any, int]]
    _readbacks: OrderedDict[int, list[NDArray[np.uint8]]]  # by size in bytes
    frame_budget: int | None  # None: TARGET_CACHE_BYTES

    def _budget(self) -> int:
        return TARGET_CACHE_BYTES if self.frame_budget is None else self.frame_budget

    def _kept_bytes(self) -> int:
        return sum(k[3] for k in self._targets.values()) + sum(
            size * len(bufs) for size, bufs in self._readbacks.items()
        )

    def _readback_buffer(self, size: int) -> NDArray[np.uint8]:
        """A buffer of `size` bytes to read an image into: a kept one that no earlier frame's
        image still views (its images are handed to the encoder off the GL thread), else a
        new one, kept while the budget allows. A 4096x4096 readback into a fresh 64 MiB cost
        81 ms, most of it the kernel's first touch of the pages."""
        bufs = self._readbacks.get(size, [])
        for buf in bufs:
            if sys.getrefcount(buf) <= _FREE_REFS:
                self._readbacks.move_to_end(size)
                return buf
        buf = np.empty(size, np.uint8)
        if self._kept_bytes() + size <= self._budget():
            self._readbacks.setdefault(size, []).append(buf)
        return buf

    def _framebuffer(
        self, w: int, h: int, targets: int, dtype: str, owned: list[Any], samples: int = 1
    ) -> Any:
        """Render targets kept between renders while they fit the frame budget (least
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
        if size > self._budget():
            owned.extend([*colour, depth, fbo])
            return fbo
        self._targets[ident] = (fbo, colour, depth, size)
        while self._kept_bytes() > self._budget() and self._readbacks:
            self._readbacks.popitem(last=False)  # buffers first: cheaper to make again
        while self._kept_bytes() > self._budget():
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
