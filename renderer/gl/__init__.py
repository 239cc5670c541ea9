"""The only code that imports moderngl: EGL context, program cache, buffers, draw, transform
feedback capture and readback."""

from renderer.gl.context import GLUnavailable, create_context
from renderer.gl.draw import Frame, GLRenderer

__all__ = ["Frame", "GLRenderer", "GLUnavailable", "create_context"]
