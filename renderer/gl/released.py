"""The GL calls where the driver spends a render's time, made with Python's GIL released.

moderngl holds the GIL for the whole of each call, and llvmpipe shades vertices and bins
triangles inside the draw call and rasterises inside glFinish and glReadPixels: during a
render every other Python thread stood still (a spinning thread got about 1% of its progress,
issue 18), so the event loop, the CPU pool's validation and encoding and any other GL worker
waited for the draw. ctypes releases the GIL around a foreign call, so these calls go through
ctypes here with exactly the arguments moderngl passes (moderngl 5.13's
MGLVertexArray_render and MGLFramebuffer_read_into, read in its source): the same GL
commands, hence the same images. Entry points come from EGL's eglGetProcAddress, the loader
glcontext itself uses for the EGL backend; through glvnd they dispatch to the context current
in the calling thread, so one table serves every GL worker.
"""

from __future__ import annotations

import ctypes
import functools
from typing import Any

import numpy as np

GL_FRAMEBUFFER = 0x8D40
GL_COLOR_ATTACHMENT0 = 0x8CE0
GL_PACK_ALIGNMENT = 0x0D05
GL_UNPACK_ALIGNMENT = 0x0CF5
GL_RGBA = 0x1908
GL_UNSIGNED_BYTE = 0x1401
GL_CLAMP_READ_COLOR = 0x891C
GL_FIXED_ONLY = 0x891D
# moderngl's index types by element size (MGLContext_vertex_array)
INDEX_TYPES = {1: 0x1401, 2: 0x1403, 4: 0x1405}

_u, _i, _p = ctypes.c_uint, ctypes.c_int, ctypes.c_void_p
_SIGNATURES: dict[str, tuple[Any, ...]] = {
    "glUseProgram": (_u,),
    "glBindVertexArray": (_u,),
    "glDrawElementsInstanced": (_u, _i, _u, _p, _i),
    "glDrawArraysInstanced": (_u, _i, _i, _i),
    "glFinish": (),
    "glClampColor": (_u, _u),
    "glBindFramebuffer": (_u, _u),
    "glReadBuffer": (_u,),
    "glPixelStorei": (_u, _i),
    "glReadPixels": (_i, _i, _i, _i, _u, _u, _p),
}


class GLCalls:
    """The entry points of _SIGNATURES, callable as attributes (`gl.glFinish()`)."""

    def __init__(self, load: Any) -> None:
        for name, args in _SIGNATURES.items():
            address = load(name.encode())
            if not address:
                raise OSError(f"eglGetProcAddress has no {name}")
            # CFUNCTYPE, not PYFUNCTYPE: ctypes drops the GIL for the call
            setattr(self, name, ctypes.CFUNCTYPE(None, *args)(address))


@functools.cache
def calls() -> GLCalls | None:
    """The process's table, or None where EGL's loader cannot give it (moderngl's own
    calls are used then)."""
    try:
        egl = ctypes.CDLL("libEGL.so.1")
        load = egl.eglGetProcAddress
        load.restype, load.argtypes = ctypes.c_void_p, [ctypes.c_char_p]
        return GLCalls(load)
    except (OSError, AttributeError):
        return None


def draw(vao: Any, mode: int, vertices: int = -1, first: int = 0) -> None:
    """vao.render(mode, vertices, first) with the GIL released."""
    gl: Any = calls()
    if gl is None or vao.scope is not None:
        vao.render(mode, vertices=vertices, first=first)
        return
    count = vao.vertices if vertices < 0 else vertices
    gl.glUseProgram(vao.program.glo)
    gl.glBindVertexArray(vao.glo)
    if vao.index_buffer is not None:
        size = vao.index_element_size
        gl.glDrawElementsInstanced(
            mode, count, INDEX_TYPES[size], first * size or None, vao.instances
        )
    else:
        gl.glDrawArraysInstanced(mode, first, count, vao.instances)


def finish(ctx: Any) -> None:
    """ctx.finish() with the GIL released: the wait for llvmpipe's rasteriser threads."""
    gl: Any = calls()
    if gl is None:
        ctx.finish()
    else:
        gl.glFinish()


def read_rgba8(
    ctx: Any, fbo: Any, out: np.ndarray, width: int, height: int, attachment: int
) -> None:
    """fbo.read_into(out, viewport=(0, 0, width, height), components=4,
    attachment=attachment, dtype="f1") with the GIL released."""
    gl: Any = calls()
    if gl is None:
        fbo.read_into(
            out, viewport=(0, 0, width, height), components=4, attachment=attachment, dtype="f1"
        )
        return
    if out.nbytes < width * height * 4 or not out.flags.c_contiguous or not out.flags.writeable:
        raise ValueError("the readback buffer is too small, not contiguous or read-only")
    gl.glClampColor(GL_CLAMP_READ_COLOR, GL_FIXED_ONLY)
    gl.glBindFramebuffer(GL_FRAMEBUFFER, fbo.glo)
    gl.glReadBuffer(GL_COLOR_ATTACHMENT0 + attachment)
    gl.glPixelStorei(GL_PACK_ALIGNMENT, 1)
    gl.glPixelStorei(GL_UNPACK_ALIGNMENT, 1)
    gl.glReadPixels(0, 0, width, height, GL_RGBA, GL_UNSIGNED_BYTE, out.ctypes.data)
    # moderngl binds back the framebuffer it has as bound (ctx.fbo)
    gl.glBindFramebuffer(GL_FRAMEBUFFER, ctx.fbo.glo if ctx.fbo is not None else 0)
