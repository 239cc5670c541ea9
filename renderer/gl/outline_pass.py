"""The outline pass: an ink line drawn into the final image's own pass after the lit surface.
The inverted hull: back faces pushed out along their normals in clip space."""

from __future__ import annotations

from typing import Any

from renderer.gl.base import RendererBase
from renderer.gl.uniforms import set_uniform
from renderer.scene import Scene

HULL_VS = """#version 330 core
uniform mat4 u_modelview; uniform mat4 u_projection; uniform mat3 u_normal_matrix;
uniform vec2 u_px;  // the outline's width, in clip units a pixel apart
in vec3 in_position; in vec3 in_normal;
void main() {
    vec4 clip = u_projection * (u_modelview * vec4(in_position, 1.0));
    vec2 dir = (u_projection * vec4(u_normal_matrix * in_normal, 0.0)).xy;
    float len = length(dir);
    if (len > 1e-12) clip.xy += dir / len * u_px * clip.w;
    gl_Position = clip;
}
"""
HULL_FS = """#version 330 core
uniform vec4 u_color;
layout(location = 0) out vec4 o_final;
void main() { o_final = u_color; }
"""


class OutlinePass(RendererBase):
    _hull_prog: Any

    def _outline(self, scene: Scene, ibo: Any, owned: list[Any], vao_for: Any) -> None:
        """The scene's outline, drawn into the bound (final image's) framebuffer."""
        self._hull(scene, ibo, owned, vao_for)

    def _hull(self, scene: Scene, ibo: Any, owned: list[Any], vao_for: Any) -> None:
        """The inverted hull: back faces pushed out along their normals by the outline's width
        in pixels (in clip space, so the width holds at any distance), drawn in its colour
        behind the lit surface, which hides it inside the silhouette."""
        import moderngl

        outline = scene.outline
        assert outline is not None
        if self._hull_prog is None:
            self._hull_prog = self.ctx.program(vertex_shader=HULL_VS, fragment_shader=HULL_FS)
        prog = self._hull_prog
        self._matrices(prog, scene)
        w, h = scene.image.width, scene.image.height
        set_uniform(prog, "u_px", (2.0 * outline.width / w, 2.0 * outline.width / h))
        set_uniform(prog, "u_color", tuple(c / 255.0 for c in outline.color))
        self.ctx.enable(moderngl.CULL_FACE)
        self.ctx.front_face = "ccw"
        self.ctx.cull_face = "front"
        vao_for(prog, ibo).render(moderngl.TRIANGLES)
        self._cull(scene.image.cull)
