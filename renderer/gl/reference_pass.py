"""The reference pass: the CPU reference (float64) lights every vertex, and at the pixel rate
a g-buffer gives the CPU every covered pixel to light and shade; the GPU only rasterises."""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer import gx, workpool
from renderer.gl import released
from renderer.gl.base import Frame
from renderer.gl.lit_pass import LitPass
from renderer.gltf.materials import srgb_decode, srgb_encode
from renderer.gx.combine import combine
from renderer.gx.evaluate import VertexResult, vertex_colours
from renderer.gx.lighting import ShadowTerm
from renderer.gx.sampling import sample
from renderer.mesh import normalize_rows
from renderer.scene import Scene, batch_scene, draw_order
from renderer.shadergen import ShaderKey

# pixels a band of the reference pixel-rate path evaluates at once (about 150 MB of float64
# working set); a test lowers it to prove the bands invisible
REFERENCE_BAND_PIXELS = 1 << 18


class ReferencePass(LitPass):
    _gbuffer: dict[tuple[str, ...], Any]  # g-buffer programs by target layout

    def _render_reference(
        self,
        scene: Scene,
        key: ShaderKey,
        capture: bool,
        timings: dict[str, float],
        owned: list[Any],
    ) -> Frame:
        t0 = time.perf_counter()
        pixel_rate = bool(key.images) and scene.lighting_rate == "pixel"
        # per-vertex values: the dump's, and the vertex rate's colours (the pixel rate
        # lights every pixel itself)
        result = (
            gx.evaluate(scene, detail=scene.outputs.vertex_detail)
            if capture or not pixel_rate
            else None
        )
        timings["lighting"] = (time.perf_counter() - t0) * 1e3
        images: dict[str, NDArray[np.uint8]] = {}
        if pixel_rate:
            images = self._reference_pixel(scene, key, timings, owned)
        elif key.images:
            assert result is not None
            uploaded: dict[tuple[Any, ...], Any] = {}
            made = [
                (self._buffer(owned, scene.mesh.positions), "3f", "in_position"),
                (self._buffer(owned, scene.mesh.normals), "3f", "in_normal"),  # the outline
                (self._buffer(owned, result.pair(0)), "4f", "in_pair0"),
                (self._buffer(owned, result.pair(1)), "4f", "in_pair1"),
            ] + [
                (self._buffer(owned, st), "2f", f"in_tc{k}")
                for k, st in enumerate(result.texcoords)
            ]

            def setup(prog: Any, view: Scene, bkey: ShaderKey) -> None:
                self._matrices(prog, view)
                self._konst(prog, view)
                self._textures(prog, view, bkey, owned, uploaded)

            def reads(prog: Any) -> list[tuple[Any, str, str]]:
                return [c for c in made if prog.get(c[2], None) is not None]

            images = self._draw_images(scene, key, setup, reads, owned, timings)
        return Frame(images, result if capture else None, key, timings)

    def _reference_pixel(
        self, scene: Scene, key: ShaderKey, timings: dict[str, float], owned: list[Any]
    ) -> dict[str, NDArray[np.uint8]]:
        """Reference accuracy at the pixel rate: the GPU rasterises eye-space position, normal,
        vertex colours and uvs into float32 targets; the CPU reference then evaluates sections
        3-8 in float64 at every covered pixel."""
        import moderngl

        mesh = scene.mesh
        # only the targets this mesh fills: a mesh without colours or uvs needs 2 of the 5
        # float32 targets (at 4096x4096 each is 256 MiB)
        layout: tuple[str, ...] = ("position", "normal")
        if mesh.colors0 is not None or mesh.colors1 is not None:
            layout += ("color0", "color1")
        if mesh.uv0 is not None or mesh.uv1 is not None:
            layout += ("uv",)
        if scene.batches:
            layout += ("batch",)  # which batch's textures and alpha mode shade the pixel
        if _mipmapped(scene) and (mesh.uv0 is not None or mesh.uv1 is not None):
            # the uvs' screen derivatives: a glTF material texture's mipmap level
            layout += ("duv0", "duv1")
        prog = self._gbuffer_program(layout)
        self._matrices(prog, scene)
        vc = list(vertex_colours(scene))
        for p in scene.linear_pairs:
            # glTF colour: the material colour is interpolated in linear light, and each
            # pixel is lit with its sRGB encoding rounded to 8 bits (semantics as at the
            # vertex rate; the hardware tier's pixel path does the same in GLSL)
            vc[p] = vc[p].copy()
            vc[p][:, :3] = srgb_decode(vc[p][:, :3] / 255.0)
        vc0, vc1 = vc
        zeros2 = np.zeros((mesh.vertex_count, 2))
        batch_of = np.full(mesh.vertex_count, -1.0)  # -1: no batch (points, lines)
        for b, batch in enumerate(scene.batches):
            batch_of[batch.first_vertex : batch.first_vertex + batch.vertex_count] = b
        arrays = {
            "in_position": (mesh.positions, "3f"),
            "in_normal": (mesh.normals, "3f"),
            "in_color0": (vc0, "4f"),
            "in_color1": (vc1, "4f"),
            "in_uv0": (mesh.uv0 if mesh.uv0 is not None else zeros2, "2f"),
            "in_uv1": (mesh.uv1 if mesh.uv1 is not None else zeros2, "2f"),
            "in_batch": (batch_of, "1f"),
        }
        content = [  # the attributes the layout's program reads
            (self._buffer(owned, arr), fmt, name)
            for name, (arr, fmt) in arrays.items()
            if prog.get(name, None) is not None
        ]
        w, h = scene.image.width, scene.image.height
        fbo = self._begin_pass(scene, len(layout), "f4", (0.0, 0.0, 0.0, 0.0), owned)
        t0 = time.perf_counter()
        if mesh.triangle_count:
            ibo = self._buffer(owned, mesh.indices, np.uint32)
            vao = self.ctx.vertex_array(prog, content, index_buffer=ibo, index_element_size=4)
            owned.append(vao)
            # the nearest surface of every batch, each culled as its material says; a BLEND
            # batch is shaded opaque here (the g-buffer keeps one surface a pixel)
            self._surfaces(vao, scene, draw_order(scene) if scene.batches else None)
        for mode, arr in ((moderngl.LINES, mesh.lines), (moderngl.POINTS, mesh.points)):
            if arr is not None and arr.size:  # glTF points and lines, after the triangles
                index = self._buffer(owned, arr, np.uint32)
                elements = self.ctx.vertex_array(
                    prog, content, index_buffer=index, index_element_size=4
                )
                owned.append(elements)
                released.draw(elements, mode)
        released.finish(self.ctx)
        timings["raster"] = (time.perf_counter() - t0) * 1e3
        timings["readback"] = 0.0
        bg = np.asarray(scene.image.background, dtype=np.uint8)
        out = {name: np.empty((h, w, 4), dtype=np.uint8) for name in key.images}
        for img in out.values():
            img[:] = bg
        # Bands of rows, read back and evaluated one at a time: every pixel is evaluated on
        # its own, so the images are the same for any band height, while the float64 working
        # set stays near REFERENCE_BAND_PIXELS whatever the image size (a 4096x4096 frame
        # peaked at 6.3 GB evaluated whole).
        shadows = self._shadow_terms(scene)  # the same maps the hardware tier reads
        band = max(1, REFERENCE_BAND_PIXELS // w)
        for y0 in range(0, h, band):  # GL rows run bottom-up
            rows = min(band, h - y0)
            t_read = time.perf_counter()
            g = {  # GL's rows, bottom-up, one pixel a row of the array
                name: np.frombuffer(
                    fbo.read(viewport=(0, y0, w, rows), components=4, attachment=k, dtype="f4"),
                    dtype=np.float32,
                ).reshape(rows * w, 4)
                for k, name in enumerate(layout)
            }
            t1 = time.perf_counter()
            timings["readback"] += (t1 - t_read) * 1e3
            covered = g["position"][:, 3].reshape(rows, w)[::-1] > 0.5  # the image's rows
            if covered.any():
                n = int(covered.sum())
                # the covered pixels in the image's order, gathered by index from GL's rows
                # (a boolean mask over the flipped view took 8 ms at 512x512), in float64
                # from here on
                flat = np.flatnonzero(covered)
                gl_index = (rows - 1 - flat // w) * w + flat % w
                c: dict[str, NDArray[np.float64]] = {
                    name: np.take(v, gl_index, axis=0).astype(np.float64) for name, v in g.items()
                }
                pos = c["position"][:, :3]
                nor = normalize_rows(c["normal"][:, :3])
                white = np.full((n, 4), 255.0)  # semantics.md section 2: no colours, white
                vcols = (
                    (
                        _rounded(c["color0"], 0 in scene.linear_pairs),
                        _rounded(c["color1"], 1 in scene.linear_pairs),
                    )
                    if "color0" in c
                    else (white, white)
                )
                uvs = c["uv"] if "uv" in c else np.zeros((n, 4))
                uv = (uvs[:, :2], uvs[:, 2:4])
                duv = (c["duv0"], c["duv1"]) if "duv0" in c else None
                top = h - y0 - rows  # the band's first row, counted from the image's top
                if not scene.batches:
                    rgba = _lit_points(scene, key.images, pos, nor, vcols, uv, duv, shadows)
                    for name, img in out.items():
                        img[top : top + rows][covered] = rgba[name]
                ids = (
                    np.floor(c["batch"][:, 0] + 0.5).astype(np.int64)
                    if scene.batches
                    else np.zeros(0, np.int64)
                )
                for b in np.unique(ids):
                    chosen = scene.batches[int(b)] if b >= 0 else None
                    view = batch_scene(scene, chosen) if chosen else replace(scene, batches=())
                    sel = ids == b
                    rgba = _lit_points(
                        view,
                        key.images,
                        pos[sel],
                        nor[sel],
                        (vcols[0][sel], vcols[1][sel]),
                        (uv[0][sel], uv[1][sel]),
                        (duv[0][sel], duv[1][sel]) if duv is not None else None,
                        shadows,  # pointwise: from each pixel's own position and N.L
                    )
                    keep = np.ones(int(sel.sum()), dtype=bool)
                    if chosen is not None and chosen.alpha == "mask":
                        # MASK: below the cutoff the pixel shows the background (the g-buffer
                        # holds the nearest surface only, not what lies behind it)
                        keep = rgba["final"][:, 3] / 255.0 >= chosen.cutoff
                    where = np.zeros_like(covered)
                    idx = np.flatnonzero(covered)[sel][keep]
                    where.reshape(-1)[idx] = True
                    for name, img in out.items():
                        img[top : top + rows][where] = rgba[name][keep]
            timings["lighting"] = timings.get("lighting", 0.0) + (time.perf_counter() - t1) * 1e3
        return out

    def _gbuffer_program(self, layout: tuple[str, ...]) -> Any:
        prog = self._gbuffer.get(layout)
        if prog is None:
            prog = self._gbuffer[layout] = self.ctx.program(
                vertex_shader=GBUFFER_VS, fragment_shader=gbuffer_fs(layout)
            )
        return prog


GBUFFER_VS = """#version 330 core
uniform mat4 u_modelview; uniform mat3 u_normal_matrix; uniform mat4 u_projection;
in vec3 in_position; in vec3 in_normal; in vec4 in_color0; in vec4 in_color1; in vec2 in_uv0; in vec2 in_uv1;
in float in_batch;
out vec3 v_position; out vec3 v_normal; out vec4 v_color0; out vec4 v_color1; out vec4 v_uv;
flat out float v_batch;
void main() {
    vec4 eye = u_modelview * vec4(in_position, 1.0);
    gl_Position = u_projection * eye;
    vec3 n = u_normal_matrix * in_normal; float nn = dot(n, n);
    v_position = eye.xyz; v_normal = nn < 1e-24 ? vec3(0.0) : n * inversesqrt(nn);
    v_color0 = in_color0; v_color1 = in_color1; v_uv = vec4(in_uv0, in_uv1); v_batch = in_batch;
}
"""

GBUFFER_OUTPUTS = {
    "position": "vec4(v_position, 1.0)",  # w: coverage
    "normal": "vec4(v_normal, 0.0)",
    "color0": "v_color0",
    "color1": "v_color1",
    "uv": "v_uv",
    "batch": "vec4(v_batch, 0.0, 0.0, 1.0)",
    "duv0": "vec4(dFdx(v_uv.xy), dFdy(v_uv.xy))",
    "duv1": "vec4(dFdx(v_uv.zw), dFdy(v_uv.zw))",
}


def gbuffer_fs(layout: tuple[str, ...]) -> str:
    """The reference pixel path's fragment shader: one float32 target per name in `layout`."""
    lines = [
        "#version 330 core",
        "in vec3 v_position; in vec3 v_normal; in vec4 v_color0; in vec4 v_color1; in vec4 v_uv;",
        "flat in float v_batch;",
    ]
    lines += [f"layout(location = {k}) out vec4 o_{n};" for k, n in enumerate(layout)]
    lines.append("void main() {")
    lines += [f"    o_{n} = {GBUFFER_OUTPUTS[n]};" for n in layout]
    lines.append("}")
    return "\n".join(lines) + "\n"


# covered pixels a thread evaluates at once: the chunks run on renderer.workpool's threads
# (numpy releases the GIL in its loops); every pixel is evaluated on its own, so the images are
# the same for any chunk size
REFERENCE_CHUNK_PIXELS = 1 << 15


def _lit_points(
    scene: Scene,
    images: tuple[str, ...],
    pos: NDArray[np.float64],
    nor: NDArray[np.float64],
    vcols: tuple[NDArray[np.float64], NDArray[np.float64]],
    uv: tuple[NDArray[np.float64], NDArray[np.float64]],
    duv: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    shadows: Mapping[int, ShadowTerm] | None = None,
) -> dict[str, NDArray[np.uint8]]:
    """Sections 3-8 at every covered pixel, in float64, chunk by chunk in parallel. `duv`:
    each pixel's uv0 and uv1 screen derivatives (du/dx, dv/dx, du/dy, dv/dy), where a glTF
    material texture needs its mipmap level; `shadows`: the shadow term of each shadowed
    light, from a pixel's eye-space position and N.L."""
    n = pos.shape[0]
    step = REFERENCE_CHUNK_PIXELS

    def one(k: int) -> dict[str, NDArray[np.uint8]]:
        s = slice(k, min(k + step, n))
        res = gx.evaluate_points(
            scene,
            pos[s],
            nor[s],
            (vcols[0][s], vcols[1][s]),
            (uv[0][s], uv[1][s]),
            shadows=shadows,
        )
        return _shade_points(scene, res, images, (duv[0][s], duv[1][s]) if duv else None)

    parts = workpool.share(one, list(range(0, n, step)))
    if len(parts) == 1:
        return parts[0]
    return {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}


def _shade_points(
    scene: Scene,
    res: VertexResult,
    images: tuple[str, ...] = (),
    duv: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> dict[str, NDArray[np.uint8]]:
    """Sections 7-8 on the CPU for evaluated points (reference accuracy, pixel rate): the final
    image and the debug images named in `images`."""
    n = res.position_eye.shape[0]
    pairs = (res.pair(0) / 255.0, res.pair(1) / 255.0)
    sampled: list[NDArray[np.float64] | None] = []
    for stage in scene.stages:
        if stage.texture is None or stage.texgen is None:
            sampled.append(None)
        else:
            texture = scene.textures[stage.texture]
            footprint = _footprint(scene, stage.texgen, duv) if texture.min_filter else None
            sampled.append(sample(texture, res.texcoords[stage.texgen], False, footprint) / 255.0)

    def u8(x: NDArray[np.float64]) -> NDArray[np.uint8]:
        return np.clip(np.floor(x * 255.0 + 0.5), 0, 255).astype(np.uint8)

    one = np.ones((n, 1))

    def texcoord0() -> NDArray[np.float64]:
        tc0 = res.texcoords[0] if res.texcoords else np.zeros((n, 2))
        return np.concatenate([tc0, np.zeros((n, 1)), one], 1)

    def texel0() -> NDArray[np.float64]:
        if sampled and sampled[0] is not None:
            return sampled[0]
        return np.concatenate([np.zeros((n, 3)), one], 1)

    makers = {
        "final": lambda: combine(scene.stages, pairs, sampled, hardware=True),
        "color0": lambda: np.concatenate([pairs[0][:, :3], one], 1),
        "alpha0": lambda: np.concatenate([np.repeat(pairs[0][:, 3:4], 3, 1), one], 1),
        "color1": lambda: np.concatenate([pairs[1][:, :3], one], 1),
        "alpha1": lambda: np.concatenate([np.repeat(pairs[1][:, 3:4], 3, 1), one], 1),
        "texcoord0": texcoord0,
        "texel0": texel0,
    }
    # the final image always: a MASK batch's cutoff reads its alpha
    return {name: u8(makers[name]()) for name in dict.fromkeys(("final", *images))}


def _rounded(colour: NDArray[np.float64], linear: bool) -> NDArray[np.float64]:
    """A pixel's interpolated vertex colour as the 8-bit values the channel works on; a glTF
    material colour was interpolated in linear light and is encoded to sRGB first."""
    if not linear:
        return np.floor(colour + 0.5)
    out = np.floor(colour + 0.5)
    out[:, :3] = np.floor(srgb_encode(colour[:, :3]) * 255.0 + 0.5)
    return out


def _mipmapped(scene: Scene) -> bool:
    """Whether a glTF material texture of the scene or its batches may be minified."""
    textures = [*scene.textures, *(t for b in scene.batches for t in b.textures)]
    return any(t.min_filter is not None for t in textures)


def _footprint(
    scene: Scene, texgen: int, duv: tuple[NDArray[np.float64], NDArray[np.float64]] | None
) -> NDArray[np.float64] | None:
    """(ds/dx, dt/dx, ds/dy, dt/dy) of a uv texgen at each pixel: its 2x3 matrix's linear part
    times the rasterised uv derivatives (None: no derivatives, or a colour texgen)."""
    tg = scene.texgens[texgen]
    if duv is None or tg.source not in ("uv0", "uv1"):
        return None
    d = duv[0 if tg.source == "uv0" else 1]
    m = np.asarray(tg.matrix, dtype=np.float64)[:, :2]  # rows s and t, columns u and v
    return np.concatenate([d[:, 0:2] @ m.T, d[:, 2:4] @ m.T], axis=1)
