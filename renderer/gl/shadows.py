"""Cast shadows (`lights[].shadows`): an extension beyond the patent, which has none
(docs/accuracy-tiers.md, Extensions). Before the lit pass, each shadowed light that a lit
channel uses gets a depth map: the mesh drawn from the light, each texel holding the depth along
the light's rays of the nearest surface. At every pixel the light's diffuse term is multiplied
by the shadow term, the share of a PCF kernel's taps around the pixel's texel whose stored depth
is not nearer than the pixel's own less the bias:

    depth' = depth - texel x (bias + (r + 1/2) x tan(theta)),   tan from |N.L| clamped to >= 0.1

where texel is a map texel's size in world units at the pixel, r the kernel's radius in texels
and theta the angle between the normal and the light (a plane tilted by theta rises by
texel x tan(theta) a texel; a tap r texels away, from a texel centre up to half a texel off,
sees it up to (r + 1/2) texels away). Taps outside the map see the light.

The hardware and fast tiers read the map in GLSL (shadergen.shadow_function); the reference tier
reads the same map, read back, in float64 (ShadowMap.term), so the tiers differ only in the
lighting arithmetic. The map is fitted in the world (the model's bounding sphere, seen along the
light's rays, or from a point or spot light's position), so the frames of a request that share
a pose and a light fixed in the world share one map (within textures_kept).
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer import shadergen
from renderer.gl.base import RendererBase
from renderer.gl.uniforms import mat32, set_uniform, write_matrix
from renderer.scene import Light, Scene, Shadows

F64 = NDArray[np.float64]

SHADOW_UNIT = 16  # the first texture unit of the shadow maps (material textures use 0-7)
# a request's frames keep at most this many maps for later frames of the same pose and light
# (beside the ones a frame draws): service.render.charge_frames charges them
KEPT_MAPS = 8
MIN_MAP, MAX_MAP = 256, 4096  # schemas.base.ShadowOptions.size's bounds
MAX_PERSPECTIVE_HALF = math.radians(60.0)  # a point light inside the model: a 120-degree map

# the map is a depth texture alone: the window depth of the nearest surface, from which the
# depth along the rays is had again (ShadowMap.linear)
SHADOW_VS = """#version 330 core
uniform mat4 u_clip;
in vec3 in_position;
void main() { gl_Position = u_clip * vec4(in_position, 1.0); }
"""
SHADOW_FS = """#version 330 core
void main() {}
"""


@dataclass(eq=False)
class Drawn:
    """A drawn depth map, kept for a request's frames: the GL R32F texture, the frame it was
    drawn in, and its texels once read back (the reference tier), row t, column s."""

    texture: Any
    frame: F64  # 4x4, world -> the light's frame: x, y across the rays, z the depth along them
    depth: NDArray[np.float32] | None = None  # window depths, [0, 1]


@dataclass(eq=False)
class ShadowMap:
    """One light's depth map and the rule that reads it."""

    lens: str  # "ortho" or "perspective" (shadergen.shadow_lens)
    drawn: Drawn
    scale: float  # uv = xy x scale + 1/2 (ortho); xy / z x scale + 1/2 (perspective)
    texel: float  # a texel's size in world units (ortho); per unit of depth (perspective)
    unproject: tuple[float, float]  # window depth w -> depth: w x a (ortho); b / (2w - 1 - a)
    bias: float
    pcf: int
    size: int

    def linear(self, w: NDArray[Any]) -> F64:
        """Stored window depths as depths along the rays (float64)."""
        a, b = self.unproject
        d: F64 = w.astype(np.float64)
        return d * a if self.lens == "ortho" else b / (2.0 * d - 1.0 - a)

    @property
    def frame(self) -> F64:
        return self.drawn.frame

    @property
    def depth(self) -> NDArray[np.float32] | None:
        return self.drawn.depth

    def frame_eye(self, view: F64) -> F64:
        """Eye space -> the light's frame, for a camera `view` (world -> eye)."""
        return self.frame @ np.linalg.inv(view)

    def term(self, view: F64, pos: F64, NL: F64) -> F64:
        """The shadow term at eye-space points `pos` with N.L `NL`, in float64: the GLSL of
        shadergen.shadow_function, line for line."""
        assert self.depth is not None
        m = self.frame_eye(view)
        q = pos @ m[:3, :3].T + m[:3, 3]
        z = q[:, 2]
        if self.lens == "ortho":
            behind = np.zeros(len(z), dtype=bool)
            uv = q[:, :2] * self.scale + 0.5
            texel = np.full(len(z), self.texel)
        else:
            behind = z <= 0.0
            safe = np.where(behind, 1.0, z)
            uv = q[:, :2] / safe[:, None] * self.scale + 0.5
            texel = z * self.texel
        c = np.clip(np.abs(NL), 0.1, 1.0)
        r = self.pcf // 2
        depth = z - texel * (self.bias + (r + 0.5) * (np.sqrt(1.0 - c * c) / c))
        t0 = np.floor(np.clip(uv, -1.0, 2.0) * self.size).astype(np.int64)
        lit = np.zeros(len(z))
        for dy in range(-r, r + 1):
            for dx in range(-r, r + 1):
                s, t = t0[:, 0] + dx, t0[:, 1] + dy
                inside = (s >= 0) & (t >= 0) & (s < self.size) & (t < self.size)
                stored = self.linear(
                    self.depth[np.clip(t, 0, self.size - 1), np.clip(s, 0, self.size - 1)]
                )
                lit += (~inside | (depth <= stored)).astype(np.float64)
        out = lit / float(self.pcf * self.pcf)
        out[behind] = 1.0
        return out


def shadowed_lights(scene: Scene) -> list[int]:
    """The lights whose shadows the scene draws: shadowed, used by a lit channel, at the pixel
    rate (a shadow is a per-pixel term)."""
    if scene.lighting_rate != "pixel":
        return []
    lit = {i for ch in scene.channels if ch.lighting for i in ch.lights}
    return [i for i, light in enumerate(scene.lights) if light.shadows is not None and i in lit]


def map_side(given: int | None, width: int, height: int) -> int:
    """A map's side: as given, else twice the larger side of the image as drawn (`width` x
    `height`, pixel art's downscale included), so that a texel is about half a pixel across the
    model (the map spans its bounding sphere)."""
    if given is not None:
        return given
    return min(MAX_MAP, max(MIN_MAP, 2 * max(width, height)))


def map_size(scene: Scene, shadows: Shadows) -> int:
    """The side of a light's map in this scene (map_side)."""
    return map_side(shadows.size, scene.image.width, scene.image.height)


def _unit(v: F64) -> F64:
    n = float(np.linalg.norm(v))
    return v / n if n > 0.0 else np.array([0.0, 0.0, -1.0])


def _frame(origin: F64, forward: F64) -> F64:
    """World -> a frame at `origin` whose z is `forward`."""
    up = np.array([0.0, 1.0, 0.0]) if abs(forward[1]) < 0.99 else np.array([1.0, 0.0, 0.0])
    x = _unit(np.cross(up, forward))
    y = np.cross(forward, x)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = x, y, forward
    m[:3, 3] = -m[:3, :3] @ origin
    return m


@dataclass(frozen=True)
class Fit:
    lens: str
    frame: F64
    clip: F64  # the light's frame -> GL clip space, for drawing the map
    scale: float
    texel: float
    unproject: tuple[float, float]


def bounding_sphere(pos: F64) -> tuple[F64, float]:
    """(centre, radius) of the posed mesh's positions, the box's centre, with a margin so that
    the outermost texels stay inside a map."""
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    centre = (lo + hi) / 2.0
    radius = float(np.sqrt(((pos - centre) ** 2).sum(axis=1).max())) if len(pos) else 0.0
    return centre, max(radius, 1e-6) * 1.01


def fit(scene: Scene, light: Light, size: int, sphere: tuple[F64, float]) -> Fit:
    """The map's frame and lens: the model's bounding sphere (world, bounding_sphere), seen
    along a far light's rays, or from a point or spot light's position."""
    centre, radius = sphere
    rot = scene.camera.view[:3, :3]
    inv = np.linalg.inv(scene.camera.view)
    p_eye = np.asarray(light.position, dtype=np.float64)
    lens = shadergen.shadow_lens(light)
    clip = np.eye(4)
    if lens == "ortho":
        # a far light sits at LARGE x its direction (presets.position_and_direction): its rays
        # travel along -P
        forward = _unit(rot.T @ -p_eye)
        frame = _frame(centre - radius * forward, forward)
        clip[0, 0] = clip[1, 1] = 1.0 / radius
        clip[2, 2], clip[2, 3] = 1.0 / radius, -1.0  # depth [0, 2r] -> [-1, 1]
        unproject = (2.0 * radius, 0.0)
        return Fit(lens, frame, clip, 1.0 / (2.0 * radius), 2.0 * radius / size, unproject)
    origin = (inv @ np.append(p_eye, 1.0))[:3]
    dist = float(np.linalg.norm(centre - origin))
    if dist > 1e-9 * radius:
        forward = _unit(centre - origin)
    elif light.kind == "spot":
        forward = _unit(rot.T @ -np.asarray(light.direction, dtype=np.float64))
    else:
        forward = np.array([0.0, -1.0, 0.0])
    half = math.asin(radius / dist) if dist > radius else MAX_PERSPECTIVE_HALF
    half = min(half, MAX_PERSPECTIVE_HALF)
    near = max(dist - radius, radius * 1e-3)
    far = dist + radius
    t = math.tan(half)
    a, b = (far + near) / (far - near), -2.0 * far * near / (far - near)
    clip[0, 0] = clip[1, 1] = 1.0 / t
    clip[2, 2], clip[2, 3] = a, b  # z_ndc = a + b / depth
    clip[3, 2], clip[3, 3] = 1.0, 0.0
    return Fit(lens, _frame(origin, forward), clip, 1.0 / (2.0 * t), 2.0 * t / size, (a, b))


class ShadowPass(RendererBase):
    """Draws the scene's shadow maps and binds them to the lit programs."""

    _shadow_prog: Any = None
    _shadow_maps: dict[int, ShadowMap] | None = None

    def _draw_shadow_maps(self, scene: Scene, owned: list[Any]) -> dict[int, ShadowMap]:
        """A map a shadowed light (shadowed_lights), drawn or found among the request's kept
        ones: the same pose and light in the world give the same map."""
        maps: dict[int, ShadowMap] = {}
        lights = shadowed_lights(scene)
        if not lights or not scene.mesh.triangle_count:
            return maps
        kept: OrderedDict[tuple[Any, ...], Drawn] | None = None
        digest = b""
        if self._kept_uploads is not None:
            kept = self._kept_uploads.setdefault(("shadow maps",), OrderedDict())
            # the pose, for finding its maps again: only where they are kept
            digest = hashlib.blake2b(
                np.ascontiguousarray(scene.mesh.positions).tobytes(), digest_size=16
            ).digest()
            digest += hashlib.blake2b(scene.mesh.indices.tobytes(), digest_size=16).digest()
        sphere = bounding_sphere(scene.mesh.positions)
        for i in lights:
            light = scene.lights[i]
            assert light.shadows is not None
            opts = light.shadows
            size = map_size(scene, opts)
            f = fit(scene, light, size, sphere)
            slot = (digest, f.lens, tuple(np.round(f.frame, 9).ravel()), size)
            drawn = kept.get(slot) if kept is not None else None
            if drawn is None:
                drawn = self._draw_map(scene, f, size, owned, kept is not None)
                if kept is not None:
                    kept[slot] = drawn
                    while len(kept) > KEPT_MAPS:
                        # the oldest: a sheet's frames come pose by pose, so an old pose's map
                        # is seldom asked again (a camera-relative light's never is). Dropped,
                        # it is released by this render's ctx.gc() (context_gc)
                        kept.popitem(last=False)
            else:
                kept.move_to_end(slot)  # type: ignore[union-attr]
            # with the kept map its frame: a later frame's float64 fit may differ in the last
            # bits
            maps[i] = ShadowMap(
                f.lens, drawn, f.scale, f.texel, f.unproject, opts.bias, opts.pcf, size
            )
        return maps

    def _draw_map(
        self, scene: Scene, f: Fit, size: int, owned: list[Any], kept: bool = False
    ) -> Drawn:
        """The map, drawn; a kept one lives until the request's frames are drawn (or it is
        the oldest of more than KEPT_MAPS), else it goes with this render's objects."""
        import moderngl

        from renderer.gl import released

        tex = self.ctx.depth_texture((size, size))
        tex.compare_func = ""  # read as values (texelFetch), not compared by the sampler
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        fbo = self.ctx.framebuffer(depth_attachment=tex)
        if not kept:
            owned.append(tex)
        owned.append(fbo)
        if self._shadow_prog is None:
            self._shadow_prog = self.ctx.program(vertex_shader=SHADOW_VS, fragment_shader=SHADOW_FS)
        prog = self._shadow_prog
        write_matrix(prog, "u_clip", mat32(f.clip @ f.frame))
        vbo = self._buffer(owned, scene.mesh.positions)
        ibo = self._buffer(owned, scene.mesh.indices, np.uint32)
        vao = self.ctx.vertex_array(
            prog, [(vbo, "3f", "in_position")], index_buffer=ibo, index_element_size=4
        )
        owned.append(vao)
        fbo.use()
        self.ctx.viewport = (0, 0, size, size)
        fbo.clear(depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.depth_func = "<"
        self.ctx.disable(moderngl.CULL_FACE)  # every surface casts, facing the light or not
        released.draw(vao, moderngl.TRIANGLES)
        return Drawn(tex, f.frame)

    def _bind_shadows(self, prog: Any, scene: Scene, key: shadergen.ShaderKey) -> None:
        maps = self._shadow_maps or {}
        for k, sk in enumerate(key.shadows):
            m = maps[sk.light]
            m.drawn.texture.use(SHADOW_UNIT + k)
            set_uniform(prog, f"u_shadow{sk.light}", SHADOW_UNIT + k)
            write_matrix(prog, f"u_shadow_frame{sk.light}", mat32(m.frame_eye(scene.camera.view)))
            set_uniform(prog, f"u_shadow_lens{sk.light}", (m.scale, m.texel, m.bias))
            set_uniform(prog, f"u_shadow_depth{sk.light}", m.unproject)

    def _shadow_terms(self, scene: Scene) -> dict[int, Any]:
        """The reference tier's shadow terms: each map read back once, then read in float64."""
        out: dict[int, Any] = {}
        view = scene.camera.view
        for i, m in (self._shadow_maps or {}).items():
            if m.drawn.depth is None:
                raw = m.drawn.texture.read()
                m.drawn.depth = np.frombuffer(raw, dtype=np.float32).reshape(m.size, m.size)

            def term(pos: F64, NL: F64, m: ShadowMap = m) -> F64:
                return m.term(view, pos, NL)

            out[i] = term
        return out
