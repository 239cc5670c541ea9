"""The hull method: back faces pushed out along their normals in clip space and drawn in the
ink colour behind the lit surface, the console technique; with a crease angle, the mesh's crease
and material-boundary edges are drawn as quads of the line's width."""

from __future__ import annotations

from typing import Any

import numpy as np

from renderer.gl import released
from renderer.gl.base import RendererBase
from renderer.gl.outline.edges import crease_edges, hull_normals, material_ids
from renderer.gl.outline.ink import INK_FS, set_ink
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
# A crease edge as a screen-aligned quad: each corner knows both ends (in_a, in_b), which end it
# sits at (in_side.x) and which side of the line (in_side.y).
CREASE_VS = """#version 330 core
uniform mat4 u_modelview; uniform mat4 u_projection;
uniform vec2 u_viewport; uniform float u_half_width; uniform bool u_ortho;
in vec3 in_a; in vec3 in_b; in vec2 in_side;
vec4 clip_of(vec3 p) {
    vec3 e = (u_modelview * vec4(p, 1.0)).xyz;
    // pulled towards the eye by 0.2% of its depth, so that the line wins the depth test
    // against the faces it lies on (along the ray: the pixel it covers stays the same)
    if (u_ortho) e.z *= 0.998; else e *= 0.998;
    return u_projection * vec4(e, 1.0);
}
void main() {
    vec4 a = clip_of(in_a), b = clip_of(in_b);
    vec2 d = (b.xy / b.w - a.xy / a.w) * u_viewport;
    float len = length(d);
    vec2 n = len > 1e-9 ? vec2(-d.y, d.x) / len : vec2(0.0);
    vec4 clip = in_side.x < 0.5 ? a : b;
    clip.xy += n * in_side.y * u_half_width * 2.0 / u_viewport * clip.w;
    gl_Position = clip;
}
"""

SHADERS = {"hull": (HULL_VS, INK_FS), "crease": (CREASE_VS, INK_FS)}


class HullMethod(RendererBase):
    def _outline_prog(self, name: str) -> Any: ...  # renderer.gl.outline.OutlinePass

    def _hull(self, scene: Scene, ibo: Any, vao_for: Any, owned: list[Any]) -> None:
        """The inverted hull: back faces pushed out along their normals (welded by position:
        edges.hull_normals) by the outline's width in pixels (in clip space, so the width holds
        at any distance), drawn in its colour behind the lit surface, which hides it inside the
        silhouette."""
        import moderngl

        outline = scene.outline
        assert outline is not None
        prog = self._outline_prog("hull")
        self._matrices(prog, scene)
        w, h = scene.image.width, scene.image.height
        set_uniform(prog, "u_px", (2.0 * outline.width / w, 2.0 * outline.width / h))
        set_ink(prog, outline)
        self.ctx.enable(moderngl.CULL_FACE)
        self.ctx.front_face = "ccw"
        self.ctx.cull_face = "front"
        normals = hull_normals(scene.mesh)
        if normals is scene.mesh.normals:
            vao = vao_for(prog, ibo)
        else:
            content = [
                (self._buffer(owned, scene.mesh.positions), "3f", "in_position"),
                (self._buffer(owned, normals), "3f", "in_normal"),
            ]
            vao = self.ctx.vertex_array(prog, content, index_buffer=ibo, index_element_size=4)
            owned.append(vao)
        released.draw(vao, moderngl.TRIANGLES)
        self._cull(scene.image.cull)

    def _creases(self, scene: Scene, owned: list[Any]) -> None:
        """The mesh's crease and material-boundary edges as quads of the line's width, depth
        tested against the lit surface (hidden edges stay hidden)."""
        import moderngl

        outline = scene.outline
        assert outline is not None and outline.crease_angle is not None
        edges = crease_edges(scene.mesh, material_ids(scene.mesh), outline.crease_angle)
        if not len(edges):
            return
        a = np.repeat(edges[:, 0], 4, axis=0)
        b = np.repeat(edges[:, 1], 4, axis=0)
        side = np.tile(np.array([[0, -1], [0, 1], [1, -1], [1, 1]], np.float32), (len(edges), 1))
        base = 4 * np.arange(len(edges), dtype=np.uint32)[:, None]
        quads = (base + np.array([0, 1, 2, 2, 1, 3], np.uint32)).ravel()
        prog = self._outline_prog("crease")
        self._matrices(prog, scene)
        w, h = scene.image.width, scene.image.height
        set_uniform(prog, "u_viewport", (float(w), float(h)))
        set_uniform(prog, "u_half_width", outline.width / 2.0)
        set_uniform(prog, "u_ortho", bool(scene.camera.projection[3, 3] == 1.0))
        set_ink(prog, outline)
        content = [
            (self._buffer(owned, a), "3f", "in_a"),
            (self._buffer(owned, b), "3f", "in_b"),
            (self._buffer(owned, side), "2f", "in_side"),
        ]
        index = self._buffer(owned, quads, np.uint32)
        vao = self.ctx.vertex_array(prog, content, index_buffer=index, index_element_size=4)
        owned.append(vao)
        self.ctx.disable(moderngl.CULL_FACE)
        released.draw(vao, moderngl.TRIANGLES)
        self._cull(scene.image.cull)
