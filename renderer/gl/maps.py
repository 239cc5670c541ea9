"""The sheet's maps (sheet.maps) for 2D lighting: each frame's view-space normals and depth,
drawn at the answer's size (after any pixel_art downscale, so that a map's cells match the
sheet's pixel for pixel) with the frame's camera and culling.

* normal: RGBA8, RGB = n * 0.5 + 0.5 of the interpolated vertex normal in eye space (x right,
  y up, z towards the viewer: what Godot's CanvasTexture and Unity's `_NormalMap` read), turned
  towards the viewer on a back face; A = the final image's alpha, so that a map lines up with
  its sprite (a pixel the sprite covers and the map's draw missed is the flat (128, 128, 255)).
* depth: 16-bit grey, 0 at the near side of the framed bounds, 65535 at their far side and on
  the background: linear in eye depth, so one scale holds across a sheet."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer.gl import released
from renderer.gl.base import RendererBase
from renderer.scene import Scene

MAPS_VS = """#version 330 core
uniform mat4 u_modelview; uniform mat4 u_projection; uniform mat3 u_normal_matrix;
in vec3 in_position; in vec3 in_normal;
out vec3 v_normal; out float v_depth;
void main() {
    vec4 e = u_modelview * vec4(in_position, 1.0);
    v_normal = u_normal_matrix * in_normal;
    v_depth = -e.z;
    gl_Position = u_projection * e;
}
"""
MAPS_FS = """#version 330 core
in vec3 v_normal; in float v_depth;
layout(location = 0) out vec4 o_map;  // the eye-space normal, and the eye depth (> 0)
void main() {
    vec3 n = dot(v_normal, v_normal) > 0.0 ? normalize(v_normal) : vec3(0.0, 0.0, 1.0);
    if (!gl_FrontFacing) n = -n;
    o_map = vec4(n, v_depth);
}
"""

FLAT = (128, 128, 255)  # the normal straight at the viewer


class MapsPass(RendererBase):
    _maps_prog: Any = None

    def _maps(self, scene: Scene, owned: list[Any], size: tuple[int, int]) -> dict[str, Any]:
        """The frame's normal (without its alpha yet: maps_alpha) and depth images."""
        import moderngl

        if self._maps_prog is None:
            self._maps_prog = self.ctx.program(vertex_shader=MAPS_VS, fragment_shader=MAPS_FS)
        prog = self._maps_prog
        w, h = size
        mesh = scene.mesh
        if not mesh.triangle_count:  # points and lines alone: no surface to map
            normal = np.zeros((h, w, 4), np.uint8)
            normal[..., :3] = FLAT
            return {"normal": normal, "depth": np.full((h, w, 1), 65535, np.uint16)}
        color = self.ctx.texture((w, h), 4, dtype="f4")
        depth = self.ctx.depth_renderbuffer((w, h))
        fbo = self.ctx.framebuffer(color_attachments=[color], depth_attachment=depth)
        index = self._buffer(owned, mesh.indices.reshape(-1), np.uint32)
        content = [
            (self._buffer(owned, mesh.positions), "3f", "in_position"),
            (self._buffer(owned, mesh.normals), "3f", "in_normal"),
        ]
        vao = self.ctx.vertex_array(prog, content, index_buffer=index, index_element_size=4)
        owned.extend([color, depth, fbo, vao])
        fbo.use()
        self.ctx.viewport = (0, 0, w, h)
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.depth_func = "<"
        self._cull(scene.image.cull)
        self._matrices(prog, scene)
        released.draw(vao, moderngl.TRIANGLES)
        raw = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32)
        got = raw.reshape(h, w, 4)[::-1]
        covered = got[..., 3] > 0.0
        normal = np.zeros((h, w, 4), np.uint8)
        rgb = np.floor((np.clip(got[..., :3], -1.0, 1.0) * 0.5 + 0.5) * 255.0 + 0.5)
        normal[..., :3] = np.where(covered[..., None], rgb, FLAT).astype(np.uint8)
        near, far = depth_range(scene)
        d = np.clip((got[..., 3] - near) / max(far - near, 1e-12), 0.0, 1.0)
        depth_image = np.where(covered, np.floor(d * 65535.0 + 0.5), 65535).astype(np.uint16)
        return {"normal": normal, "depth": depth_image[..., None]}

    def _coverage(self, scene: Scene, owned: list[Any]) -> NDArray[np.bool_]:
        """Which pixels of the drawn image the mesh covers (at each pixel's centre), for the
        silhouette ring on a background that is not transparent, where the final alpha says
        nothing of the figure (the ring drew nothing on the page's opaque default)."""
        w, h = scene.image.width, scene.image.height
        if not scene.mesh.triangle_count:
            return np.zeros((h, w), bool)
        depth = self._maps(scene, owned, (w, h))["depth"][..., 0]
        return np.asarray(depth < 65535)


def depth_range(scene: Scene) -> tuple[float, float]:
    """The eye depths of the framed box's nearest and farthest corners."""
    lo, hi = scene.framed if scene.framed is not None else scene.mesh.bounds()
    corners = np.array(
        [[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    eye = corners @ scene.camera.view.T
    depths = -eye[:, 2]
    return float(depths.min()), float(depths.max())


def maps_alpha(maps: dict[str, NDArray[Any]], final: NDArray[np.uint8]) -> dict[str, Any]:
    """The normal map given the finished sprite's alpha (its binary alpha, its silhouette
    ring): the map covers what the sprite covers."""
    out = dict(maps)
    normal = maps["normal"].copy()
    normal[..., 3] = final[..., 3]
    out["normal"] = normal
    return out
