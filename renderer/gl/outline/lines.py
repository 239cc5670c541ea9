"""The lines method: a screen-space line from depth, normal and material-id discontinuities,
widened to exactly `width` pixels by a jump flood (Rong and Tan's jump flooding; "The Quest for
Very Wide Outlines" uses it for the same purpose), so that its width is constant and exact.

1. The surface buffer (screen.py's): eye-space position, material id, face normal.
2. Marks: the figure's boundary pixels (a neighbour is background), and with `inner` the near
   side of every depth discontinuity inside the figure (one part over another: a contour) and
   one side of every crease or material boundary.
3. Two jump floods give every pixel its nearest contour seed and its nearest crease seed,
   starting at the power of two past the width (a pixel farther than the width needs none).
4. One full-screen pass inks, in the final image's own (multisampled) pass: a pixel within
   `width` of a contour seed on its far side (the background, or a surface behind the seed's
   and apart from it: the line lies outside the nearer part, as the hull's), and a covered pixel
   within `width / 2` of a crease seed (a line centred on the crease). Nothing else is inked:
   where two parts merely overlap, the line along the nearer one's contour is `width` wide, not a
   blob (the hull inks every pixel of a farther surface within `width` of a nearer part)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from renderer.gl.base import RendererBase
from renderer.gl.maps import depth_range
from renderer.gl.outline.ink import set_ink
from renderer.gl.outline.screen import _SURFACE_READ, DEPTH_EPS, MARK_MAIN, SCREEN_VS
from renderer.gl.uniforms import set_uniform
from renderer.scene import Scene

DEFAULT_CREASE = 60.0  # degrees: inner lines where the surface bends more (Blender's default)

# Two surfaces, not one bent one, when each pixel lies off the other's tangent plane (screen.py
# asks it of either): across a convex edge seen at a grazing angle one of the two lies on the
# other's plane, and the screen method's test took such an edge for a gap, inking dashes along
# the far face (a hat brim's top edge); a surface over another leaves both planes
_LINES_READ = _SURFACE_READ.replace(
    "float gap = max(abs(dot(np, d)), abs(dot(nq, d)));",
    "float gap = min(abs(dot(np, d)), abs(dot(nq, d)));",
)
assert _LINES_READ != _SURFACE_READ

LINE_MARK_FS = (
    _LINES_READ
    + """
uniform float u_crease_cos; uniform bool u_inner;
layout(location = 0) out vec4 o_mark;  // r: a contour seed; g: a crease seed
ivec2 p; vec4 sp; vec3 np; float edge = 0.0, crease = 0.0;  // edge: a contour
void neighbour(ivec2 step, bool crease_side) {
    ivec2 q = p + step;
    if (!inside(q)) { edge = 1.0; return; }  // the image's edge bounds the figure too
    vec4 sq = texelFetch(u_surface, q, 0);
    if (sq.w == 0.0) { edge = 1.0; return; }
    if (!u_inner) return;
    vec3 nq = texelFetch(u_normal, q, 0).xyz;
    if (apart(sp, np, sq, nq)) {
        if (-sp.z < -sq.z) edge = 1.0;
    } else if (crease_side && (dot(np, nq) < u_crease_cos || sp.w != sq.w)) {
        crease = 1.0;
    }
}
"""
    + MARK_MAIN
)
# a seed texture holds each pixel's nearest seed's pixel (x, y), or -1 for none yet
SEED_INIT_FS = """#version 330 core
uniform sampler2D u_mark; uniform int u_channel;
layout(location = 0) out vec2 o_seed;
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    o_seed = texelFetch(u_mark, p, 0)[u_channel] > 0.5 ? vec2(p) : vec2(-1.0);
}
"""
JUMP_FS = """#version 330 core
uniform sampler2D u_seeds; uniform int u_step;
layout(location = 0) out vec2 o_seed;
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy), size = textureSize(u_seeds, 0);
    vec2 best = texelFetch(u_seeds, p, 0).xy;
    float bd = best.x < 0.0 ? 1e30 : distance(best, vec2(p));
    for (int dy = -1; dy <= 1; dy++) {
        for (int dx = -1; dx <= 1; dx++) {
            ivec2 q = p + ivec2(dx, dy) * u_step;
            if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, size))) continue;
            vec2 s = texelFetch(u_seeds, q, 0).xy;
            if (s.x < 0.0) continue;
            float d = distance(s, vec2(p));
            if (d < bd) { bd = d; best = s; }
        }
    }
    o_seed = best;
}
"""
LINE_INK_FS = (
    _LINES_READ
    + """
uniform sampler2D u_contour; uniform sampler2D u_crease;
uniform float u_width; uniform bool u_inner; uniform bool u_creases; uniform vec4 u_color;
uniform float u_near;  // width_by_depth: the framed bounds' nearest depth; 0: one width
uniform bool u_seeds_out;  // material ink: write the seed's pixel, recoloured after readback
layout(location = 0) out vec4 o_final;
vec4 ink(ivec2 seed) { return u_seeds_out ? vec4(vec2(seed), 0.0, 1.0) : u_color; }
float width_at(ivec2 q) {
    if (u_near <= 0.0) return u_width;
    float z = -texelFetch(u_surface, q, 0).z;
    return z > 0.0 ? clamp(u_width * u_near / z, 1.0, u_width) : u_width;
}
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 sp = texelFetch(u_surface, p, 0);
    vec2 s = texelFetch(u_contour, p, 0).xy;
    if (s.x >= 0.0) {
        float d = distance(s, vec2(p));
        if (d > 0.0 && d <= width_at(ivec2(s))) {
            ivec2 q = ivec2(s);
            vec4 sq = texelFetch(u_surface, q, 0);
            if (sp.w == 0.0) { o_final = ink(q); return; }
            vec3 np = texelFetch(u_normal, p, 0).xyz, nq = texelFetch(u_normal, q, 0).xyz;
            if (u_inner && -sp.z > -sq.z && apart(sp, np, sq, nq)) { o_final = ink(q); return; }
        }
    }
    if (u_creases && sp.w > 0.0) {
        vec2 c = texelFetch(u_crease, p, 0).xy;
        if (c.x >= 0.0 && distance(c, vec2(p)) <= width_at(ivec2(c)) * 0.5) {
            o_final = ink(ivec2(c)); return;
        }
    }
    discard;
}
"""
)

SHADERS = {
    "line_mark": (SCREEN_VS, LINE_MARK_FS),
    "seed_init": (SCREEN_VS, SEED_INIT_FS),
    "jump": (SCREEN_VS, JUMP_FS),
    "line_ink": (SCREEN_VS, LINE_INK_FS),
}


MATERIAL_INK = 0.45  # outline.color material: the surface's lit colour times this


def material_ink(final: Any, seeds: Any) -> Any:
    """The final image with each ink pixel (its seed's pixel, from lines' seed target, rows from
    the top, GL's x and y) the lit colour of that seed darkened: the line takes the colour of
    the surface it outlines, as anime line art does. Alpha: the seed's."""
    h = final.shape[0]
    ys, xs = np.nonzero(seeds[..., 0] >= 0.0)
    if not len(xs):
        return final
    sx = seeds[ys, xs, 0].astype(np.intp)
    sy = (h - 1 - seeds[ys, xs, 1]).astype(np.intp)  # GL's y counts from the bottom
    out = final.copy()
    colour = final[sy, sx].astype(np.float64)
    out[ys, xs, :3] = np.floor(colour[:, :3] * MATERIAL_INK + 0.5).astype(np.uint8)
    out[ys, xs, 3] = final[sy, sx, 3]
    return out


class LinesMethod(RendererBase):
    _ink_seeds: Any = None  # material ink: the last lines pass's seeds, for material_ink
    if TYPE_CHECKING:  # OutlinePass's, and screen.ScreenMethod's (beside this in its bases)

        def _outline_prog(self, name: str) -> Any: ...

        def _full_screen(self, prog: Any, owned: list[Any]) -> None: ...

        def _marks(
            self,
            scene: Scene,
            ibo: Any,
            owned: list[Any],
            prog_name: str,
            values: tuple[tuple[str, Any], ...],
        ) -> tuple[Any, Any]: ...

    def _lines(self, scene: Scene, ibo: Any, owned: list[Any]) -> None:
        """The lines method (the module's docstring), inked into the bound target."""
        import moderngl

        outline = scene.outline
        assert outline is not None
        target = self.ctx.fbo  # the final image's (multisampled) pass
        w, h = scene.image.width, scene.image.height
        inner = outline.inner
        crease = outline.crease_angle if outline.crease_angle is not None else DEFAULT_CREASE
        values = (("u_inner", inner), ("u_crease_cos", math.cos(math.radians(crease))))
        mark, raw = self._marks(scene, ibo, owned, "line_mark", values)
        # the marks read back (a few MB at most): their box bounds every later pass (the ink
        # lies within the width of a mark), and a figure without a crease floods once
        ys, xs = np.nonzero((raw[..., 0] > 127) | (raw[..., 1] > 127))
        if not len(xs):
            self.ctx.enable(moderngl.DEPTH_TEST)
            self._cull(scene.image.cull)
            target.use()
            return
        reach = math.ceil(outline.width) + 1
        x0, y0 = max(int(xs.min()) - reach, 0), max(int(ys.min()) - reach, 0)
        x1, y1 = min(int(xs.max()) + reach + 1, w), min(int(ys.max()) + reach + 1, h)
        box = (x0, y0, x1 - x0, y1 - y0)
        creases = inner and bool((raw[..., 1] > 127).any())

        # the floods start at the power of two at or past the width (a flood from step k
        # reaches 2k - 1 pixels): no pixel farther than the width needs a seed
        first = 1 << max(0, math.ceil(math.log2(max(outline.width, 1.0))))
        steps = []
        step = first
        while step >= 1:
            steps.append(step)
            step //= 2
        steps.append(1)  # JFA+1: one more pass at step 1 mends the flood's rare misses
        floods = []
        for channel in (0, 1) if creases else (0,):
            ping = [self.ctx.texture((w, h), 2, dtype="f4") for _ in range(2)]
            fbos = [self.ctx.framebuffer(color_attachments=[t]) for t in ping]
            owned.extend([*ping, *fbos])
            for t, fbo in zip(ping, fbos, strict=True):
                t.filter = (moderngl.NEAREST, moderngl.NEAREST)
                fbo.clear(-1.0, -1.0, 0.0, 0.0)  # no seed outside the box
            mark.use(2)
            fbos[0].use()
            self.ctx.viewport = box  # the full-screen triangle covers the box alone
            prog = self._outline_prog("seed_init")
            set_uniform(prog, "u_mark", 2)
            set_uniform(prog, "u_channel", channel)
            self._full_screen(prog, owned)
            prog = self._outline_prog("jump")
            at = 0
            for step in steps:
                ping[at].use(3)
                fbos[1 - at].use()
                self.ctx.viewport = box
                set_uniform(prog, "u_seeds", 3)
                set_uniform(prog, "u_step", step)
                self._full_screen(prog, owned)
                at = 1 - at
            floods.append(ping[at])

        seeds = None
        if outline.material_ink:  # the ink's seeds into a target of their own, read back
            seeds = self.ctx.texture((w, h), 2, dtype="f4")
            seed_fbo = self.ctx.framebuffer(color_attachments=[seeds])
            owned.extend([seeds, seed_fbo])
            seed_fbo.clear(-1.0, -1.0, 0.0, 0.0)
            seed_fbo.use()
        else:
            target.use()
        self.ctx.viewport = box
        floods[0].use(4)
        floods[-1].use(5)
        prog = self._outline_prog("line_ink")
        for name, value in (
            ("u_surface", 0),
            ("u_normal", 1),
            ("u_depth_eps", DEPTH_EPS),
            ("u_contour", 4),
            ("u_crease", 5),
            ("u_width", outline.width),
            ("u_inner", inner),
            ("u_creases", creases),
            ("u_near", depth_range(scene)[0] if outline.width_by_depth else 0.0),
            ("u_seeds_out", seeds is not None),
        ):
            set_uniform(prog, name, value)
        set_ink(prog, outline)
        self._full_screen(prog, owned)
        if seeds is not None:
            raw_seeds = np.frombuffer(seed_fbo.read(components=2, dtype="f4"), np.float32)
            self._ink_seeds = raw_seeds.reshape(h, w, 2)[::-1].copy()  # rows from the top
            target.use()
        self.ctx.viewport = (0, 0, w, h)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self._cull(scene.image.cull)
