"""The ink every outline method shares: the flat ink colour its draws write into the final
image's own pass (before the multisample resolve, so that the line's edge is anti-aliased
with the surface's), and how a method's programs are built once a renderer."""

from __future__ import annotations

from typing import Any

from renderer.gl.uniforms import set_uniform
from renderer.scene import Outline

INK_FS = """#version 330 core
uniform vec4 u_color;
layout(location = 0) out vec4 o_final;
void main() { o_final = u_color; }
"""


def set_ink(prog: Any, outline: Outline) -> None:
    """The program's ink colour: the outline's, straight alpha in 0..1."""
    set_uniform(prog, "u_color", tuple(c / 255.0 for c in outline.color))
