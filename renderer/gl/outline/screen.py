"""The screen method: the mesh drawn once more into a surface buffer (eye-space position,
material id, face normal); a full-screen pass marks the pixels on the near side of every depth
discontinuity and, with a crease angle, those whose neighbour is across a crease or another
material; each mark then inks the pixels within the width."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.errors import SceneError
from renderer.gl import released
from renderer.gl.base import RendererBase
from renderer.gl.outline.edges import _material_id
from renderer.gl.outline.ink import set_ink
from renderer.gl.uniforms import set_uniform
from renderer.scene import Scene

SURFACE_VS = """#version 330 core
uniform mat4 u_modelview; uniform mat4 u_projection;
in vec3 in_position; in float in_material; out vec3 v_eye; flat out float v_id;
void main() {
    vec4 e = u_modelview * vec4(in_position, 1.0);
    v_eye = e.xyz;
    v_id = in_material;
    gl_Position = u_projection * e;
}
"""
SURFACE_FS = """#version 330 core
in vec3 v_eye; flat in float v_id;  // the primitive's material, from 1; 0 is the background
layout(location = 0) out vec4 o_surface;  // eye-space position, id
layout(location = 1) out vec4 o_normal;   // the face's eye-space normal, towards the eye
void main() {
    vec3 c = cross(dFdx(v_eye), dFdy(v_eye));
    vec3 n = dot(c, c) > 0.0 ? normalize(c) : vec3(0.0, 0.0, 1.0);
    if (dot(n, v_eye) > 0.0) n = -n;
    o_surface = vec4(v_eye, v_id);
    o_normal = vec4(n, 0.0);
}
"""
SCREEN_VS = """#version 330 core
void main() {  // one triangle over the whole viewport
    vec2 p = vec2(float((gl_VertexID & 1) << 2) - 1.0, float((gl_VertexID & 2) << 1) - 1.0);
    gl_Position = vec4(p, 0.0, 1.0);
}
"""
_SURFACE_READ = """#version 330 core
uniform sampler2D u_surface; uniform sampler2D u_normal;
uniform float u_depth_eps;  // a surface gap, relative to the depth, that is a discontinuity
bool inside(ivec2 q) { return all(greaterThanEqual(q, ivec2(0))) && all(lessThan(q, textureSize(u_surface, 0))); }
bool apart(vec4 sp, vec3 np, vec4 sq, vec3 nq) {
    // two surfaces, not one bent surface: a pixel lies off the other's tangent plane by more
    // than u_depth_eps of the depth, and the step between them leaves a tangent plane by more
    // than 15 degrees (so that the long steps across a grazing, faceted surface are not taken
    // for a gap: facets bend by less)
    vec3 d = sq.xyz - sp.xyz;
    float gap = max(abs(dot(np, d)), abs(dot(nq, d)));
    return gap > u_depth_eps * max(-sp.z, -sq.z) && gap > 0.26 * length(d);
}
"""
# a mark pass's main(): each covered pixel asks its four neighbours (`neighbour`, the method's
# own, sets `edge` and `crease`) and keeps a mark where either is set
MARK_MAIN = """void main() {
    p = ivec2(gl_FragCoord.xy);
    sp = texelFetch(u_surface, p, 0);
    if (sp.w == 0.0) discard;  // the background is never marked (cleared to 0)
    np = texelFetch(u_normal, p, 0).xyz;
    // creases from the +x and +y neighbours only: one side of the crease, a line 1 px wide
    neighbour(ivec2(1, 0), true);
    neighbour(ivec2(0, 1), true);
    neighbour(ivec2(-1, 0), false);
    neighbour(ivec2(0, -1), false);
    if (edge == 0.0 && crease == 0.0) discard;
    o_mark = vec4(edge, crease, 0.0, 1.0);
}
"""
MARK_FS = (
    _SURFACE_READ
    + """
uniform float u_crease_cos; uniform bool u_creases;
layout(location = 0) out vec4 o_mark;  // r: near side of a discontinuity; g: beside a crease
ivec2 p; vec4 sp; vec3 np; float edge = 0.0, crease = 0.0;
void neighbour(ivec2 step, bool crease_side) {
    ivec2 q = p + step;
    if (!inside(q)) return;
    vec4 sq = texelFetch(u_surface, q, 0);
    if (sq.w == 0.0) { edge = 1.0; return; }
    vec3 nq = texelFetch(u_normal, q, 0).xyz;
    if (apart(sp, np, sq, nq)) {
        if (-sp.z < -sq.z) edge = 1.0;
    } else if (crease_side && u_creases && (dot(np, nq) < u_crease_cos || sp.w != sq.w)) {
        crease = 1.0;
    }
}
"""
    + MARK_MAIN
)
# Each marked pixel, read back, is drawn as a square point as wide as the line's reach; its
# fragments ink the pixels within the width (a disc). Cheaper than a full-screen pass that
# searches a disc around every pixel: the marks are a few thousand of 262,144 pixels at 512².
INK_VS = """#version 330 core
uniform vec2 u_viewport; uniform float u_size;
in vec3 in_mark;  // the marked pixel's centre (x, y), its kind (1 near, 2 crease, 3 both)
flat out vec3 v_mark;
void main() {
    v_mark = in_mark;
    gl_Position = vec4(in_mark.xy / u_viewport * 2.0 - 1.0, 0.0, 1.0);
    gl_PointSize = u_size;
}
"""
INK_POINT_FS = (
    _SURFACE_READ
    + """
uniform float u_width; uniform float u_crease_radius; uniform vec4 u_color;
flat in vec3 v_mark;
layout(location = 0) out vec4 o_final;
void main() {
    vec2 o = floor(gl_FragCoord.xy) - floor(v_mark.xy);
    float d2 = dot(o, o);
    ivec2 p = ivec2(gl_FragCoord.xy), q = ivec2(v_mark.xy);
    vec4 sp = texelFetch(u_surface, p, 0);
    int kind = int(v_mark.z);
    if ((kind & 2) != 0 && d2 <= u_crease_radius * u_crease_radius && sp.w > 0.0) {
        o_final = u_color; return;
    }
    if ((kind & 1) != 0 && d2 > 0.0 && d2 <= u_width * u_width) {
        // the silhouette's line lies on the far side of its near pixel, as the hull's
        vec4 sq = texelFetch(u_surface, q, 0);
        vec3 np = texelFetch(u_normal, p, 0).xyz, nq = texelFetch(u_normal, q, 0).xyz;
        if (sp.w == 0.0 || (-sp.z > -sq.z && apart(sp, np, sq, nq))) { o_final = u_color; return; }
    }
    discard;
}
"""
)
DEPTH_EPS = 0.01
# The ink's work is its marks times the square each covers, known once the marks are read back:
# bounded before it is drawn, at about 2 s of llvmpipe on this project's 2 cores (59,382 marks
# of a knot at 512 px inked 988M fragments in 12.2 s at width 64, 65M in 0.9 s at width 16: some
# 75M a second), and drawn in chunks of about 0.1 s that check the request's deadline
MAX_INK_FRAGMENTS = 1 << 27
INK_CHUNK_FRAGMENTS = 1 << 23


SHADERS = {
    "surface": (SURFACE_VS, SURFACE_FS),
    "mark": (SCREEN_VS, MARK_FS),
    "ink": (INK_VS, INK_POINT_FS),
}


class ScreenMethod(RendererBase):
    deadline: float | None = None  # perf_counter seconds: set by whoever draws for a request

    def _outline_prog(self, name: str) -> Any: ...  # renderer.gl.outline.OutlinePass

    def _surface_buffer(self, scene: Scene, ibo: Any, owned: list[Any]) -> tuple[Any, Any]:
        """The mesh drawn into eye-space position and material id (f4) and face normal (f2)
        textures, nearest-filtered; left with depth test and culling off (the screen passes
        after it draw full-screen)."""
        import moderngl

        w, h = scene.image.width, scene.image.height
        surface = self.ctx.texture((w, h), 4, dtype="f4")
        normal = self.ctx.texture((w, h), 4, dtype="f2")
        depth = self.ctx.depth_renderbuffer((w, h))
        gbuf = self.ctx.framebuffer(color_attachments=[surface, normal], depth_attachment=depth)
        owned.extend([surface, normal, depth, gbuf])
        for tex in (surface, normal):
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        gbuf.use()
        gbuf.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        prog = self._outline_prog("surface")
        self._matrices(prog, scene)
        mesh = scene.mesh
        ids = np.ones(mesh.vertex_count, np.float32)
        for p in mesh.primitives:
            ids[p.first_vertex : p.first_vertex + p.vertex_count] = _material_id(p.material)
        content = [
            (self._buffer(owned, mesh.positions), "3f", "in_position"),
            (self._buffer(owned, ids), "1f", "in_material"),
        ]
        vao = self.ctx.vertex_array(prog, content, index_buffer=ibo, index_element_size=4)
        owned.append(vao)
        self._surfaces(vao, scene)
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        return surface, normal

    def _full_screen(self, prog: Any, owned: list[Any]) -> None:
        """`prog` drawn once over the viewport (SCREEN_VS's one triangle)."""
        import moderngl

        vao = self.ctx.vertex_array(prog, [])
        owned.append(vao)
        released.draw(vao, moderngl.TRIANGLES, vertices=3)

    def _marks(
        self,
        scene: Scene,
        ibo: Any,
        owned: list[Any],
        prog_name: str,
        values: tuple[tuple[str, Any], ...],
    ) -> tuple[Any, NDArray[np.uint8]]:
        """The surface buffer (bound to units 0 and 1, where it stays for the passes after),
        the marks program `prog_name` drawn over it with its `values`, and its RGBA8 marks
        texture with the marks read back (rows from the bottom, as GL's)."""
        import moderngl

        w, h = scene.image.width, scene.image.height
        surface, normal = self._surface_buffer(scene, ibo, owned)
        mark = self.ctx.texture((w, h), 4, dtype="f1")
        marks = self.ctx.framebuffer(color_attachments=[mark])
        owned.extend([mark, marks])
        mark.filter = (moderngl.NEAREST, moderngl.NEAREST)
        surface.use(0)
        normal.use(1)
        marks.use()
        marks.clear(0.0, 0.0, 0.0, 0.0)
        prog = self._outline_prog(prog_name)
        surface_values = (("u_surface", 0), ("u_normal", 1), ("u_depth_eps", DEPTH_EPS))
        for name, value in (*surface_values, *values):
            set_uniform(prog, name, value)
        self._full_screen(prog, owned)
        raw = np.frombuffer(marks.read(components=4, dtype="f1"), np.uint8).reshape(h, w, 4)
        return mark, raw

    def _screen(self, scene: Scene, ibo: Any, owned: list[Any]) -> None:
        """The screen-space method: surface buffer, marks, ink (the module's docstring)."""
        import moderngl

        outline = scene.outline
        assert outline is not None
        target = self.ctx.fbo  # the final image's (multisampled) pass
        creases = outline.crease_angle is not None
        crease_cos = math.cos(math.radians(outline.crease_angle or 0.0))
        values = (("u_creases", creases), ("u_crease_cos", crease_cos))
        _, raw = self._marks(scene, ibo, owned, "mark", values)
        kind = (raw[..., 0] > 127).astype(np.uint8) | ((raw[..., 1] > 127).astype(np.uint8) << 1)
        ys, xs = np.nonzero(kind)
        target.use()
        if len(xs):
            self._ink(scene, np.stack([xs + 0.5, ys + 0.5, kind[ys, xs]], axis=1), owned)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self._cull(scene.image.cull)

    def _ink(self, scene: Scene, points: NDArray[np.float64], owned: list[Any]) -> None:
        """Each mark (pixel centre, kind) drawn as a point as wide as the line's reach into
        the bound target; its fragments ink the pixels within the width."""
        import moderngl

        outline = scene.outline
        assert outline is not None
        w, h = scene.image.width, scene.image.height
        prog = self._outline_prog("ink")
        reach = math.ceil(outline.width)
        size = 2 * reach + 1
        work = len(points) * size * size
        if work > MAX_INK_FRAGMENTS:
            raise SceneError(
                ("outline", "width"),
                f"the screen outline would ink {len(points):,} marked pixels {size}x{size} each "
                f"({work:,} fragments, past {MAX_INK_FRAGMENTS:,}): a narrower width, a larger "
                "crease angle or a smaller image marks less",
            )
        values = (
            ("u_surface", 0),
            ("u_normal", 1),
            ("u_depth_eps", DEPTH_EPS),
            ("u_viewport", (float(w), float(h))),
            ("u_size", float(2 * reach + 1)),
            ("u_width", outline.width),
            ("u_crease_radius", max(0.0, (outline.width - 1.0) / 2.0)),
        )
        for name, value in values:
            set_uniform(prog, name, value)
        set_ink(prog, outline)
        ink = self.ctx.vertex_array(prog, [(self._buffer(owned, points), "3f", "in_mark")])
        owned.append(ink)
        self.ctx.enable(moderngl.PROGRAM_POINT_SIZE)
        # in chunks, each finished before the next, so that a draw past the request's deadline
        # stops within a chunk and frees the GL thread (a 4096^2 frame of marks at width 64
        # drew for over 19 minutes in one call)
        n, per = len(points), max(1, INK_CHUNK_FRAGMENTS // (size * size))
        try:
            for first in range(0, n, per):
                if first:
                    released.finish(self.ctx)
                    if self.deadline is not None and time.perf_counter() > self.deadline:
                        raise TimeoutError("the screen outline's ink passed the render timeout")
                released.draw(ink, moderngl.POINTS, vertices=min(per, n - first), first=first)
        finally:
            self.ctx.disable(moderngl.PROGRAM_POINT_SIZE)
