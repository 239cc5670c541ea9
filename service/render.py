"""In-process rendering shared by the command line, the batch runner and the HTTP worker:
document -> frozen scene -> GL frame -> PNG bytes and the per-vertex dump."""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import orjson

from renderer import budget
from renderer.errors import SceneError
from renderer.gl import GLRenderer
from renderer.gl.draw import Frame, finish_frames
from renderer.gx.evaluate import dump_arrays
from renderer.images import encode_pngs
from renderer.mesh import Mesh, MeshLimits
from renderer.scene import Scene as RenderScene
from schemas import scene as doc
from schemas.boundary import to_render_scene
from service.frames import (
    animation_png,
    direction_runs,
    durations_ms,
    frames_meta,
    sheet_columns,
    sheet_png,
)
from service.frames.sheet import DEFAULT_MAX_SIZE, Grid, page_name, sprite_sheet

STAGES = ("decode", "lighting", "raster", "readback", "encode")


@dataclass
class RenderResult:
    scene: RenderScene
    vertices: dict[str, Any] | None  # the dump, as dump_arrays gives it (arrays for lists)
    images: dict[str, bytes] = field(default_factory=dict)
    shader_key: str = ""
    timings_ms: dict[str, float] = field(default_factory=dict)


_local = threading.local()


def thread_renderer() -> GLRenderer:
    """This thread's renderer (a GL context is current in one thread only)."""
    r = getattr(_local, "renderer", None)
    if r is None:
        r = _local.renderer = GLRenderer()
    return r


def render_scene(scene: RenderScene, renderer: GLRenderer, decode_ms: float = 0.0) -> RenderResult:
    return finish_render(scene, renderer.render(scene), decode_ms)


def finish_render(scene: RenderScene, frame: Frame, decode_ms: float = 0.0) -> RenderResult:
    """PNG encoding and the dump: no GL, so the service runs them off the GL thread, where
    they overlap the next request's draw."""
    t0 = time.perf_counter()
    images = encode_pngs(frame.images)
    vertices = None
    if frame.vertices is not None:
        vertices = dump_arrays(frame.vertices, detail=scene.outputs.vertex_detail)
    # encode: the answer's payload, PNGs and the dump alike
    timings = {"decode": decode_ms, **frame.timings_ms, "encode": (time.perf_counter() - t0) * 1e3}
    return RenderResult(
        scene,
        vertices,
        images,
        frame.key.canonical(),
        {k: round(timings.get(k, 0.0), 3) for k in STAGES},
    )


def render_document(
    document: doc.Scene,
    *,
    base_dir: Path | None = None,
    limits: MeshLimits | None = None,
    renderer: GLRenderer | None = None,
    mesh: Mesh | None = None,
) -> RenderResult:
    t0 = time.perf_counter()
    scene = to_render_scene(document, base_dir=base_dir, limits=limits, mesh=mesh)
    decode_ms = (time.perf_counter() - t0) * 1e3
    return render_scene(scene, renderer or thread_renderer(), decode_ms)


def render_frames(
    document: doc.Scene, *, base_dir: Path | None = None, renderer: GLRenderer | None = None
) -> tuple[list[RenderResult], list[Frame]]:
    """Every frame of a document with views or a turntable (one for a document without):
    the mesh and textures decoded once, the frames drawn on one context with one program."""
    from schemas.boundary import request_scenes

    t0 = time.perf_counter()
    scenes = request_scenes(document, base_dir=base_dir)
    decode_ms = (time.perf_counter() - t0) * 1e3
    r = renderer or thread_renderer()
    # drawn, then finished together: a counted palette is one over the whole sheet
    with r.textures_kept():  # uploaded once for every frame
        drawn = [r.render(s, finished=False) for s in scenes]
    frames = finish_frames(drawn, scenes)
    results = [
        finish_render(s, f, decode_ms if k == 0 else 0.0)
        for k, (s, f) in enumerate(zip(scenes, frames, strict=True))
    ]
    return results, frames


def sheet_and_frames(
    results: list[RenderResult], frames: list[Frame]
) -> tuple[dict[str, bytes], dict[str, Any], Grid]:
    """The sprite sheet of the final images, a PNG a page (and each map's pages) by file
    name, frames.json (the grid, and each frame's cell, view and projection) and the grid."""
    scenes = [r.scene for r in results]
    pngs, grid = sheet_png(scenes, frames)
    images = {page_name(k): png for k, png in enumerate(pngs)}
    images |= map_sheets(scenes, frames, grid)
    return images, frames_meta(scenes, grid), grid


def image_answer(
    scenes: list[RenderScene], frames: list[Frame], decode_ms: float, animated: bool
) -> tuple[RenderResult, bytes]:
    """A request of several frames answered by one image: the sprite sheet, or the animated
    PNG. Only that image is encoded (the frames' own PNGs would be thrown away); the result
    carries every stage's time summed over the frames."""
    t0 = time.perf_counter()
    columns = sheet_columns(scenes)
    if animated:
        # the clip's own timing when the request samples times (or sheet.fps), else 10 fps
        layout = scenes[0].sheet
        timed = columns is not None or (layout is not None and layout.fps is not None)
        content = animation_png(frames, durations_ms(scenes) if timed else None)
    else:
        pngs, _ = sheet_png(scenes, frames)
        if len(pngs) > 1:
            raise SceneError(
                ("sheet", "max_size"),
                f"the sheet takes {len(pngs)} pages of at most {grid_limit(scenes)} px and a PNG "
                "answer is one image: ask for a zip (every page and every engine's file) or a "
                "larger max_size",
            )
        content = pngs[0]
    timings = {k: sum(f.timings_ms.get(k, 0.0) for f in frames) for k in STAGES}
    timings["decode"] = decode_ms
    timings["encode"] = (time.perf_counter() - t0) * 1e3
    result = RenderResult(
        scenes[0],
        None,
        {},
        frames[0].key.canonical(),
        {k: round(v, 3) for k, v in timings.items()},
    )
    return result, content


def write_frames(results: list[RenderResult], frames: list[Frame], out: Path) -> list[str]:
    """frames/NNN/ (each frame's files), sprite_sheet.png and frames.json, as the zip answer."""
    written = []
    for i, result in enumerate(results):
        written += [
            f"frames/{i:03d}/{n}" for n in write_outputs(result, out / "frames" / f"{i:03d}")
        ]
    sheets, meta, grid = sheet_and_frames(results, frames)
    for name, data in sheets.items():
        (out / name).write_bytes(data)
    (out / "animation.png").write_bytes(animation_png(frames))
    (out / "frames.json").write_text(json.dumps(meta, indent=1))
    extra = sheet_files([r.scene for r in results], frames, grid)
    for name, data in extra.items():
        (out / name).write_bytes(data)
    return [*written, *sheets, "animation.png", "frames.json", *extra]


def grid_limit(scenes: list[RenderScene]) -> int:
    layout = scenes[0].sheet
    return layout.max_size if layout is not None else DEFAULT_MAX_SIZE


def map_sheets(scenes: list[RenderScene], frames: list[Frame], grid: Grid) -> dict[str, bytes]:
    """The sheet's maps (sheet.maps): each map's pages, cell for cell as the sprite sheet's,
    from each frame's map images (renderer.gl.maps)."""
    from renderer.images import encode_png

    layout = scenes[0].sheet
    out: dict[str, bytes] = {}
    for kind in layout.maps if layout is not None else ():
        images = [f.maps[kind] for f in frames]  # (H, W, C): normal RGBA8, depth 16-bit grey
        # the depth sheet's background, and the cells' padding, lie at the far side
        fill = 65535 if kind == "depth" else 0
        pages = sprite_sheet(grid, images, images[0].shape[2], images[0].dtype, fill)
        for k, page in enumerate(pages):
            out[page_name(k, kind=kind)] = encode_png(page)
    return out


def sheet_files(scenes: list[RenderScene], frames: list[Frame], grid: Grid) -> dict[str, bytes]:
    """Every engine's sheet file (service.frames.formats: sheet.json for Phaser and Aseprite
    importers, sheet.pixi.json, sheet.tres for Godot 4, sheet.godot3.tres) and, for a request of
    several animation times, one animated PNG a direction at the clip's own timing
    (animation_NN.png)."""
    from service.frames.formats import describe, files

    out = files(describe(scenes, grid))
    if sheet_columns(scenes) is not None:
        for d, (first, last, ms) in enumerate(direction_runs(scenes)):
            out[f"animation_{d:02d}.png"] = animation_png(frames[first : last + 1], ms)
    return out


def json_bytes(value: Any) -> bytes:
    """Compact JSON of a value that may hold the dump (lists or `dump_arrays`'s arrays):
    orjson, about 10x the standard library's speed on these nested float lists, writes the
    arrays with the same bytes as their lists (a test holds it to that)."""
    return orjson.dumps(value, option=orjson.OPT_SERIALIZE_NUMPY)


def write_outputs(result: RenderResult, out: Path) -> list[str]:
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, png in result.images.items():
        (out / f"{name}.png").write_bytes(png)
        written.append(f"{name}.png")
    if result.vertices is not None:
        (out / "vertices.json").write_bytes(json_bytes(result.vertices))
        written.append("vertices.json")
    return written


# what a frame holds while a request is answered: its images as RGBA (the final and any other
# asked for) and its PNG, with room for the multisampled and outline targets of the draw
FRAME_BYTES_A_PIXEL = 12
# what the answer's container adds a pixel of every image it carries, beyond the images' PNGs:
# a zip copies each PNG (stored), JSON holds each as base64 (4/3, rounded up), an animated PNG
# encodes the frames again; a PNG answer is the final image's PNG itself (a sheet: its RGBA and
# PNG, sheet_bytes). At 4096x4096 with all 7 images as a zip that is 88 bytes a pixel in all,
# where the server was measured at +1,372 MiB (scripts/peak_memory.py)
ANSWER_BYTES_A_PIXEL = {
    "image/png": 0,
    "image/apng": 4,
    "application/zip": 4,
    "application/json": 6,
}


def charge_frames(
    document: doc.Scene, spent: budget.Budget, answer: str = "application/json"
) -> None:
    """Frames times pixels, charged before anything is decoded: a 64-frame turntable at
    2048x2048 peaked at 2.3 GiB, and every frame's images are held until the answer is packed;
    then the answer's own bytes, the sheet's included (sized by its frames, never `columns`)."""
    frames = document.frame_count()
    field: tuple[str | int, ...] = ("image",)
    if document.animation is not None and document.animation.sampled() > 1:
        field = ("animation", document.animation.sampling_field())
    elif document.views is not None:
        field = ("views",)
    elif document.turntable is not None:
        field = ("turntable", "frames")
    pixels = document.image.width * document.image.height * document.downscale() ** 2
    images = max(len(document.outputs.images), 1)
    per_pixel = FRAME_BYTES_A_PIXEL + 4 * (images - 1)
    spent.charge(
        frames * pixels * per_pixel,
        field,
        f"{frames} frame(s) of {document.image.width}x{document.image.height}",
    )
    charge_shadow_maps(document, spent, frames)
    out_pixels = document.image.width * document.image.height
    # the other images' PNGs (the final's is in FRAME_BYTES_A_PIXEL), then the container
    answer_images = 1 if answer in ("image/png", "image/apng") else images
    per_image = 4 * (answer_images - 1) + answer_images * ANSWER_BYTES_A_PIXEL.get(answer, 6)
    sheet = 2 * sheet_bytes(document) if document.several() else 0  # its RGBA and its PNG
    # sheet.maps: each frame keeps its normal (RGBA8) and depth (16-bit) images
    maps = document.sheet.maps if document.sheet is not None else []
    sheet += frames * out_pixels * (4 * ("normal" in maps) + 2 * ("depth" in maps))
    spent.charge(
        frames * out_pixels * per_image + sheet,
        field,
        f"the {answer} answer of {frames} frame(s)",
    )


def charge_shadow_maps(document: doc.Scene, spent: budget.Budget, frames: int) -> None:
    """Each shadowed light's depth map (4 bytes a texel; the reference tier reads it back, 4
    more), and those a request's frames keep for later frames (renderer.gl.shadows)."""
    from renderer.gl.shadows import KEPT_MAPS, map_side

    k = document.downscale()
    w, h = document.image.width * k, document.image.height * k  # as drawn
    sizes = [
        (i, map_side(opts.size, w, h))
        for i, light in enumerate(document.lights)
        if (opts := light.shadow_options()) is not None
    ]
    if not sizes:
        return
    side = max(size for _, size in sizes)
    live = min(frames * len(sizes), KEPT_MAPS + len(sizes))
    per_texel = 8 if document.accuracy == "reference" else 4
    spent.charge(
        live * side**2 * per_texel,
        ("lights", sizes[0][0], "shadows"),
        f"{live} shadow map(s) of {side}x{side}",
    )


def sheet_bytes(document: doc.Scene) -> int:
    """The sprite sheet's RGBA: its cells (frames, `columns` a row, never more than the frames:
    service.frames.sheet.sprite_sheet) with their padding."""
    from service.frames.sheet import grid_shape, place

    anim = document.animation
    times = anim.sampled() if anim is not None else 1
    layout = document.sheet
    directions = document.directions()
    runs = (
        [c.sampled() for c in anim.clips for _ in range(directions)]
        if anim is not None and anim.clips is not None
        else [times] * directions
    )
    longest = max(runs) if times > 1 else None  # as sheet_columns gives the scenes' times
    columns, _ = grid_shape(
        document.frame_count(), longest, layout.columns if layout is not None else None
    )
    pad = layout.padding if layout is not None else 0
    w, h = document.image.width, document.image.height
    max_size = layout.max_size if layout is not None else DEFAULT_MAX_SIZE
    places = place(runs, (w, h), pad, columns, max_size, len(runs) > directions)
    maps = 1 + (len(layout.maps) if layout is not None else 0)  # each map a sheet as large
    width = pad + places.columns * (w + pad)
    return maps * 4 * width * sum(pad + r * (h + pad) for r in places.page_rows)
