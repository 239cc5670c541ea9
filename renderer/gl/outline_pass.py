"""The outline pass: an ink line drawn into the final image's own pass, after the lit surface
and before the multisample resolve. Two methods (schemas.scene.Outline says when each is better):

* hull: back faces pushed out along their normals in clip space and drawn in the ink colour
  behind the lit surface, the console technique; with a crease angle, the mesh's crease and
  material-boundary edges are drawn as quads of the line's width.
* screen: the mesh drawn once more into a surface buffer (eye-space position, material id,
  face normal); a full-screen pass marks the pixels on the near side of every depth
  discontinuity and, with a crease angle, those whose neighbour is across a crease or another
  material; a second full-screen pass inks every pixel within the width of a mark."""

from __future__ import annotations

import math
import time
import weakref
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.errors import SceneError
from renderer.gl import released
from renderer.gl.base import RendererBase
from renderer.gl.uniforms import set_uniform
from renderer.mesh import Mesh, weld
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
INK_FS = """#version 330 core
uniform vec4 u_color;
layout(location = 0) out vec4 o_final;
void main() { o_final = u_color; }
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
MARK_FS = (
    _SURFACE_READ
    + """
uniform float u_crease_cos; uniform bool u_creases;
layout(location = 0) out vec4 o_mark;  // r: near side of a discontinuity; g: beside a crease
ivec2 p; vec4 sp; vec3 np; float near = 0.0, crease = 0.0;
void neighbour(ivec2 step, bool crease_side) {
    ivec2 q = p + step;
    if (!inside(q)) return;
    vec4 sq = texelFetch(u_surface, q, 0);
    if (sq.w == 0.0) { near = 1.0; return; }
    vec3 nq = texelFetch(u_normal, q, 0).xyz;
    if (apart(sp, np, sq, nq)) {
        if (-sp.z < -sq.z) near = 1.0;
    } else if (crease_side && u_creases && (dot(np, nq) < u_crease_cos || sp.w != sq.w)) {
        crease = 1.0;
    }
}
void main() {
    p = ivec2(gl_FragCoord.xy);
    sp = texelFetch(u_surface, p, 0);
    if (sp.w == 0.0) discard;  // the background is never the near side (cleared to 0)
    np = texelFetch(u_normal, p, 0).xyz;
    // creases from the +x and +y neighbours only: one side of the crease, a line 1 px wide
    neighbour(ivec2(1, 0), true);
    neighbour(ivec2(0, 1), true);
    neighbour(ivec2(-1, 0), false);
    neighbour(ivec2(0, -1), false);
    if (near == 0.0 && crease == 0.0) discard;
    o_mark = vec4(near, crease, 0.0, 1.0);
}
"""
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


class OutlinePass(RendererBase):
    _outline_progs: dict[str, Any]
    deadline: float | None = None  # perf_counter seconds: set by whoever draws for a request

    def _outline_prog(self, name: str) -> Any:
        prog = self._outline_progs.get(name)
        if prog is None:
            vs, fs = {
                "hull": (HULL_VS, INK_FS),
                "crease": (CREASE_VS, INK_FS),
                "surface": (SURFACE_VS, SURFACE_FS),
                "mark": (SCREEN_VS, MARK_FS),
                "ink": (INK_VS, INK_POINT_FS),
            }[name]
            prog = self._outline_progs[name] = self.ctx.program(
                vertex_shader=vs, fragment_shader=fs
            )
        return prog

    def _outline(self, scene: Scene, ibo: Any, owned: list[Any], vao_for: Any) -> None:
        """The scene's outline, drawn into the bound (final image's) framebuffer."""
        outline = scene.outline
        assert outline is not None
        if outline.method == "screen":
            self._screen(scene, ibo, owned)
            return
        self._hull(scene, ibo, vao_for)
        if outline.crease_angle is not None:
            self._creases(scene, owned)

    def _hull(self, scene: Scene, ibo: Any, vao_for: Any) -> None:
        """The inverted hull: back faces pushed out along their normals by the outline's width
        in pixels (in clip space, so the width holds at any distance), drawn in its colour
        behind the lit surface, which hides it inside the silhouette."""
        import moderngl

        outline = scene.outline
        assert outline is not None
        prog = self._outline_prog("hull")
        self._matrices(prog, scene)
        w, h = scene.image.width, scene.image.height
        set_uniform(prog, "u_px", (2.0 * outline.width / w, 2.0 * outline.width / h))
        set_uniform(prog, "u_color", tuple(c / 255.0 for c in outline.color))
        self.ctx.enable(moderngl.CULL_FACE)
        self.ctx.front_face = "ccw"
        self.ctx.cull_face = "front"
        released.draw(vao_for(prog, ibo), moderngl.TRIANGLES)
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
        set_uniform(prog, "u_color", tuple(c / 255.0 for c in outline.color))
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

    def _screen(self, scene: Scene, ibo: Any, owned: list[Any]) -> None:
        """The screen-space method: surface buffer, marks, ink (the module's docstring)."""
        import moderngl

        outline = scene.outline
        assert outline is not None
        target = self.ctx.fbo  # the final image's (multisampled) pass
        w, h = scene.image.width, scene.image.height
        surface = self.ctx.texture((w, h), 4, dtype="f4")
        normal = self.ctx.texture((w, h), 4, dtype="f2")
        depth = self.ctx.depth_renderbuffer((w, h))
        mark = self.ctx.texture((w, h), 4, dtype="f1")
        gbuf = self.ctx.framebuffer(color_attachments=[surface, normal], depth_attachment=depth)
        marks = self.ctx.framebuffer(color_attachments=[mark])
        owned.extend([surface, normal, depth, mark, gbuf, marks])
        for tex in (surface, normal, mark):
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
        surface.use(0)
        normal.use(1)
        creases = outline.crease_angle is not None
        crease_cos = math.cos(math.radians(outline.crease_angle or 0.0))
        marks.use()
        marks.clear(0.0, 0.0, 0.0, 0.0)
        prog = self._outline_prog("mark")
        values: tuple[tuple[str, Any], ...] = (
            ("u_surface", 0),
            ("u_normal", 1),
            ("u_depth_eps", DEPTH_EPS),
            ("u_creases", creases),
            ("u_crease_cos", crease_cos),
        )
        for name, value in values:
            set_uniform(prog, name, value)
        empty = self.ctx.vertex_array(prog, [])
        owned.append(empty)
        released.draw(empty, moderngl.TRIANGLES, vertices=3)
        raw = np.frombuffer(marks.read(components=4, dtype="f1"), np.uint8).reshape(h, w, 4)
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
            ("u_color", tuple(c / 255.0 for c in outline.color)),
        )
        for name, value in values:
            set_uniform(prog, name, value)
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


def _material_id(material: int | None) -> float:
    return 1.0 if material is None else material + 2.0  # glTF's default material is 1


def material_ids(mesh: Mesh) -> NDArray[np.int64] | None:
    """Each triangle's glTF material (-1: the default one), or None for a mesh of one."""
    if len({p.material for p in mesh.primitives}) < 2:
        return None
    ids = np.full(mesh.triangle_count, -1, np.int64)
    for p in mesh.primitives:
        material = -1 if p.material is None else p.material
        ids[p.first_triangle : p.first_triangle + p.triangle_count] = material
    return ids


def crease_edges(
    mesh: Mesh, material_of: NDArray[np.int64] | None, crease_angle: float
) -> NDArray[np.float64]:
    """(E, 2, 3) end points of the edges shared by exactly two triangles (vertices welded by
    position, as glTF splits them at hard edges) whose faces bend by more than `crease_angle`
    degrees or have different materials. Kept per mesh and angle while the mesh lives (the
    frames of a turntable share one)."""
    kept = _CREASES.setdefault(mesh, {})
    found = kept.get(crease_angle)
    if found is None:
        found = kept[crease_angle] = _crease_edges(mesh, material_of, crease_angle)
    return found


_CREASES: weakref.WeakKeyDictionary[Mesh, dict[float, NDArray[np.float64]]] = (
    weakref.WeakKeyDictionary()
)


def _crease_edges(
    mesh: Mesh, material_of: NDArray[np.int64] | None, crease_angle: float
) -> NDArray[np.float64]:
    if not mesh.triangle_count:
        return np.zeros((0, 2, 3))
    tris = np.asarray(mesh.indices, np.int64).reshape(-1, 3)
    first, welded = weld(mesh.positions)
    positions = np.asarray(mesh.positions, np.float64)[first]
    faces = welded[tris]
    p = positions[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    length = np.linalg.norm(n, axis=1)
    n = n / np.where(length > 0, length, 1.0)[:, None]
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    owner = np.tile(np.arange(len(faces)), 3)
    # degenerate triangles have no face to bend
    valid = np.tile(length > 0, 3) & (e[:, 0] != e[:, 1])
    e, owner = np.sort(e[valid], axis=1), owner[valid]
    keys = e[:, 0] * len(positions) + e[:, 1]
    order = np.argsort(keys, kind="stable")
    keys, owner = keys[order], owner[order]
    _, start, count = np.unique(keys, return_index=True, return_counts=True)
    pair = start[count == 2]  # shared by exactly two faces
    f0, f1 = owner[pair], owner[pair + 1]
    bend = (n[f0] * n[f1]).sum(axis=1) < math.cos(math.radians(crease_angle))
    if material_of is not None:
        bend |= material_of[f0] != material_of[f1]
    chosen = keys[pair[bend]]
    ends = np.stack([chosen // len(positions), chosen % len(positions)], axis=1)
    return np.asarray(positions[ends], np.float64)
