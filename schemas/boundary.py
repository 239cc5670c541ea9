"""The one boundary: a validated scene document becomes the renderer's frozen scene.

Loads the mesh, fills the light registers from the presets (semantics.md section 5), moves
lights into eye space, resolves defaults (camera framing, channel masks, the default stage) and
checks the bounds that need resolved values (coefficients from presets, mesh extent).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from renderer import builtins, framing, gltf, load
from renderer import mesh as meshes
from renderer.errors import SceneError
from renderer.finish import Finish
from renderer.gx import presets
from renderer.images import decode_image
from renderer.scene import (
    ImageSettings,
    Light,
    Outline,
    Outputs,
    SheetLayout,
    Stage,
    StageOp,
    Texgen,
    Texture,
)
from renderer.scene import Scene as RenderScene
from schemas import scene as doc
from schemas.base import CHANNEL_NAMES, MAX_COEFFICIENT
from schemas.cameras import frame_cameras, make_camera
from schemas.materials import make_batches, material_mesh, material_uvs
from schemas.scene import stage_ops, stage_uses_texture

F64 = NDArray[np.float64]
WHITE_TEXEL = np.full((1, 1, 4), 255, dtype=np.uint8)
DEFAULT_TEXTURE_SIZE = 4096  # TOONLIT_MAX_TEXTURE_SIZE: the Milk Truck and Damaged Helmet use 2048


def gltf_options(document: doc.Scene) -> gltf.GltfOptions:
    """What the scene asks of the glTF loader."""
    weights = document.mesh.morph_weights or {}
    anim = document.animation
    return gltf.GltfOptions(
        morph_weights={int(k): tuple(v) for k, v in weights.items()},
        animation=(anim.index, anim.time) if anim is not None else None,
        # in place holds the root at the first sampled time (gltf.poses sets it); one time
        # alone is already where it is held
        hold_root_at=anim.time if anim is not None and anim.in_place and anim.sampling() else None,
        material_colors=any(
            getattr(document.channels, name).material_source == "gltf" for name in CHANNEL_NAMES
        ),
        material_slots=frozenset(t.material for t in document.textures if t.material),
    )


def load_mesh(
    m: doc.Mesh,
    *,
    base_dir: Path | None = None,
    limits: meshes.MeshLimits | None = None,
    options: gltf.GltfOptions | None = None,
) -> meshes.Mesh:
    if m.builtin is not None:
        return builtins.builtin(m.builtin, m.detail, limits)
    if m.model is not None:
        raise SceneError(
            ("mesh", "model"),
            "a stored model is rendered by the service that stored it: toonlit render --server "
            "URL (or send the .glb itself)",
        )
    if m.arrays is not None:
        a = m.arrays
        return meshes.from_arrays(a.positions, a.normals, a.colors, a.uvs, a.indices, limits)
    if m.glb is not None:
        data = load.decode_base64(m.glb, ("mesh", "glb"))
        return gltf.from_glb(data, limits=limits, options=options)
    if m.gltf is not None:
        return gltf.from_gltf(m.gltf, limits=limits, options=options)
    return load.load_file(_model_file(m, base_dir), limits=limits, options=options)


def _vec(v: F64 | list[float]) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def make_light(i: int, light: doc.Light, view: F64) -> Light:
    pos = None if light.position is None else np.array(light.position, dtype=np.float64)
    direction = None if light.direction is None else np.array(light.direction, dtype=np.float64)
    if light.space == "world":
        # Lights are given in world space and moved by V: position as a point, direction as a
        # vector (semantics.md section 2).
        if pos is not None:
            pos = view[:3, :3] @ pos + view[:3, 3]
        if direction is not None:
            direction = view[:3, :3] @ direction
    P, D = presets.position_and_direction(
        light.kind,
        None if pos is None else _vec(pos),
        None if direction is None else _vec(direction),
    )
    if light.kind == "spot":
        a = presets.spot_coefficients(light.spot.fn, light.spot.cutoff)
        k = presets.distance_coefficients(
            light.distance.fn, light.distance.ref_distance, light.distance.ref_brightness
        )
        sources = {"a": "spot", "k": "distance"}
    elif light.kind == "specular":
        a, k = presets.shininess_coefficients(light.shininess)
        sources = {"a": "shininess", "k": "shininess"}
    else:
        a = (1.0, 0.0, 0.0)
        # A point light may still fade with distance; with the default `off` preset this is
        # the table's (1, 0, 0).
        k = (
            presets.distance_coefficients(
                light.distance.fn, light.distance.ref_distance, light.distance.ref_brightness
            )
            if light.kind == "point"
            else (1.0, 0.0, 0.0)
        )
        sources = {"a": "a", "k": "distance" if light.kind == "point" else "k"}
    if light.a is not None:
        a, sources["a"] = _vec(light.a), "a"
    if light.k is not None:
        k, sources["k"] = _vec(light.k), "k"
    for name, coeffs in (("a", a), ("k", k)):
        worst = max(abs(x) for x in coeffs)
        if not worst <= MAX_COEFFICIENT:
            raise SceneError(
                ("lights", i, sources[name]),
                f"gives {name} = {[round(x, 6) for x in coeffs]}, beyond the bound "
                f"{MAX_COEFFICIENT:g} on |{name}_i|",
            )
    color = (light.color[0], light.color[1], light.color[2], light.color[3])
    return Light(light.kind, color, P, D, a, k)


def _stage(stage: doc.Stage) -> Stage:
    colour, alpha = stage_ops(stage)
    uses = stage_uses_texture(stage)
    k = stage.konst
    return Stage(
        texgen=stage.texgen if uses else None,
        texture=stage.texture if uses else None,
        raster=stage.raster,
        color=StageOp(**colour),
        alpha=StageOp(**alpha),
        konst=(k[0], k[1], k[2], k[3]),
    )


def default_stages(document: doc.Scene) -> list[doc.Stage]:
    """Without stages: `modulate` of texture 0 and pair 0 when a texture exists, else `passclr`
    of pair 0 (semantics.md section 8)."""
    if document.stages:
        return list(document.stages)
    if document.textures:
        return [doc.Stage(preset="modulate", texgen=0, texture=0, raster="pair0")]
    return [doc.Stage(preset="passclr", raster="pair0")]


def make_texture(
    t: int, tex: doc.Texture, mesh: meshes.Mesh, max_size: int = DEFAULT_TEXTURE_SIZE
) -> Texture:
    if tex.material is not None:
        # each batch brings its own image for this slot (make_batches); white where none
        return Texture(WHITE_TEXEL, tex.filter, tex.wrap, tex.texel_rule)
    if tex.rows is not None:
        texels = np.array(tex.rows, dtype=np.uint8)
    elif tex.png is not None:
        texels = decode_image(
            load.decode_base64(tex.png, ("textures", t, "png")), ("textures", t, "png")
        )
    else:
        assert tex.mesh_image is not None
        if tex.mesh_image >= len(mesh.images) or not mesh.images[tex.mesh_image]:
            raise SceneError(
                ("textures", t, "mesh_image"),
                f"the mesh has no embedded image {tex.mesh_image} (it has {len(mesh.images)})",
            )
        texels = decode_image(mesh.images[tex.mesh_image], ("textures", t, "mesh_image"), max_size)
    return Texture(np.ascontiguousarray(texels), tex.filter, tex.wrap, tex.texel_rule)


def to_render_scene(
    document: doc.Scene,
    *,
    base_dir: Path | None = None,
    limits: meshes.MeshLimits | None = None,
    mesh: meshes.Mesh | None = None,
    max_texture_size: int = DEFAULT_TEXTURE_SIZE,
) -> RenderScene:
    """The frozen renderer scene. `mesh` may be passed when the caller loaded it already (a
    multipart upload, with `gltf_options(document)`); `base_dir` resolves the command line's
    `mesh.file`."""
    if mesh is None:
        mesh = load_mesh(
            document.mesh, base_dir=base_dir, limits=limits, options=gltf_options(document)
        )
    warnings = list(mesh.warnings)
    img = document.image
    camera = make_camera(document.camera, mesh, img.width, img.height, warnings)
    if mesh.cameras and (document.camera is None or document.camera.gltf is None):
        warnings.append(
            f'the model has {len(mesh.cameras)} camera(s), not used; camera: {{"gltf": N}} uses one'
        )
    if (
        document.outline is not None
        and document.accuracy == "reference"
        and document.lighting_rate == "pixel"
    ):
        warnings.append("outline is not drawn at the reference pixel rate (a CPU-shaded frame)")
    if img.samples > 1 and document.accuracy == "reference" and document.lighting_rate == "pixel":
        warnings.append(
            "image.samples is not applied at the reference pixel rate (the CPU shades one "
            "point a pixel)"
        )
    lights = tuple(make_light(i, light, camera.view) for i, light in enumerate(document.lights))
    textures = tuple(
        make_texture(t, tex, mesh, max_texture_size) for t, tex in enumerate(document.textures)
    )
    mesh, channels = material_mesh(document, mesh)
    mesh = material_uvs(document, mesh, default_stages(document))
    batches = make_batches(document, mesh, textures, max_texture_size, warnings)
    r = document.registers

    def rgba(v: list[int]) -> tuple[int, int, int, int]:
        return (v[0], v[1], v[2], v[3])

    texgens = tuple(
        Texgen(t.source, (_vec(t.matrix[0]), _vec(t.matrix[1]))) for t in document.texgens
    )
    out = document.outputs
    # pixel art draws `downscale` times larger and reduces after the draw (renderer.finish)
    scale = document.downscale()
    sheet = None
    if document.sheet is not None:
        pivots = {"center": (0.5, 0.5), "bottom_center": (0.5, 1.0)}
        p = document.sheet.pivot
        sheet = SheetLayout(
            document.sheet.columns,
            document.sheet.padding,
            document.sheet.trim,
            pivots[p] if isinstance(p, str) else (p[0], p[1]),
            document.sheet.fps,
        )
    return RenderScene(
        sheet=sheet,
        mesh=mesh,
        camera=camera,
        # "material" culls per batch; a mesh without materials has glTF's default (one-sided)
        image=ImageSettings(
            img.width * scale,
            img.height * scale,
            rgba(img.background),
            "back" if img.cull == "material" else img.cull,
            img.samples,
        ),
        lights=lights,
        channels=(channels[0], channels[1], channels[2], channels[3]),
        material=(rgba(r.material0), rgba(r.material1)),
        ambient=(rgba(r.ambient0), rgba(r.ambient1)),
        texgens=texgens,
        textures=textures,
        stages=tuple(_stage(s) for s in default_stages(document)),
        accuracy=document.accuracy,
        lighting_rate=document.lighting_rate,
        outputs=Outputs(tuple(out.images), out.vertices, out.vertex_detail),
        warnings=tuple(warnings),
        batches=batches,
        outline=(
            Outline(
                rgba(document.outline.color),
                document.outline.width * scale,  # the same width in the answer's pixels
                document.outline.method,
                document.outline.crease_angle,
            )
            if document.outline is not None and document.outline.method != "silhouette"
            else None
        ),
        finish=finish_of(document),
    )


def finish_of(document: doc.Scene) -> Finish | None:
    """The finish after the draw: pixel art's reduction, binary alpha and palette, and the
    silhouette outline (drawn on the reduced image)."""
    art, line = document.pixel_art, document.outline
    ring = None
    if line is not None and line.method == "silhouette":
        c = line.color
        ring = ((c[0], c[1], c[2], c[3]), max(1, round(line.width)))
    if art is None and ring is None:
        return None
    return Finish(
        downscale=art.downscale if art is not None else 1,
        alpha_threshold=art.alpha_threshold if art is not None else None,
        palette=art.palette if art is not None else 0,
        silhouette=ring,
    )


def frame_scenes(
    base: RenderScene,
    document: doc.Scene,
    box: framing.Box | None = None,
    time: float | None = None,
) -> list[RenderScene]:
    """One renderer scene a direction: the base scene (mesh, textures, batches decoded once)
    with each direction's camera, fitted to `box` (default: the mesh's bounds), and its lights
    moved into that camera's eye space. One frame for a request without views or turntable
    (with `box`, its automatic camera fitted to the box)."""
    cameras = frame_cameras(document, base.mesh, box)
    if cameras is None:
        if box is None:
            return [replace(base, time=time, framed=_box(base.mesh.bounds()))]
        img = document.image
        cameras = [make_camera(document.camera, base.mesh, img.width, img.height, [], box)]
    framed = _box(box if box is not None else base.mesh.bounds())
    return [
        replace(
            base,
            camera=cam,
            lights=tuple(make_light(i, light, cam.view) for i, light in enumerate(document.lights)),
            direction=d,
            time=time,
            framed=framed,
        )
        for d, cam in enumerate(cameras)
    ]


def _box(box: framing.Box) -> tuple[tuple[float, ...], tuple[float, ...]]:
    return tuple(float(x) for x in box[0]), tuple(float(x) for x in box[1])


def request_scenes(
    document: doc.Scene,
    *,
    base_dir: Path | None = None,
    limits: meshes.MeshLimits | None = None,
    glb: bytes | None = None,
    mesh: meshes.Mesh | None = None,
    max_texture_size: int = DEFAULT_TEXTURE_SIZE,
) -> list[RenderScene]:
    """Every frame of the request: directions (views, a turntable, or the one camera) by
    animation times, direction-major (a sheet's rows are directions, its columns times). With
    several times the model is read and decoded once and posed once a time
    (renderer.gltf.scene.poses); with shared framing every frame's camera fits the union of
    the poses' bounds. `glb` is an uploaded model (a multipart part)."""
    anim = document.animation
    if anim is None or not anim.sampling():
        if mesh is None and glb is not None:
            mesh = gltf.from_glb(glb, limits=limits, source="mesh", options=gltf_options(document))
        base = to_render_scene(
            document, base_dir=base_dir, limits=limits, mesh=mesh, max_texture_size=max_texture_size
        )
        box = base.mesh.bounds() if document.framing == "shared" else None
        return frame_scenes(base, document, box, anim.time if anim is not None else None)
    g = open_model(document.mesh, base_dir=base_dir, limits=limits, glb=glb)
    posed, times = gltf.poses(
        g, limits, gltf_options(document), times=anim.times, frames=anim.frames
    )
    bases = [
        to_render_scene(document, limits=limits, mesh=m, max_texture_size=max_texture_size)
        for m in posed
    ]
    box = framing.union([b.mesh.bounds() for b in bases]) if document.shared_framing() else None
    per_time = [frame_scenes(b, document, box, t) for b, t in zip(bases, times, strict=True)]
    return [per_time[j][d] for d in range(len(per_time[0])) for j in range(len(per_time))]


def open_model(
    m: doc.Mesh,
    *,
    base_dir: Path | None = None,
    limits: meshes.MeshLimits | None = None,
    glb: bytes | None = None,
) -> gltf.Gltf:
    """The glTF model of a mesh field (or the uploaded .glb), opened once for several poses."""
    from renderer.gltf.container import parse_glb

    if glb is not None:
        doc_, binary = parse_glb(glb)
        return gltf.open_gltf(doc_, binary, limits=limits, source="mesh")
    if m.glb is not None:
        doc_, binary = parse_glb(load.decode_base64(m.glb, ("mesh", "glb")))
        return gltf.open_gltf(doc_, binary, limits=limits, source="glb")
    if m.gltf is not None:
        return gltf.open_gltf(m.gltf, limits=limits)
    return load.open_file(_model_file(m, base_dir), limits=limits)


def _model_file(m: doc.Mesh, base_dir: Path | None) -> str:
    """The command line's `mesh.file`, relative to the scene file's folder."""
    assert m.file is not None  # the one mesh source left
    path = Path(m.file)
    if base_dir is not None and not path.is_absolute():
        path = base_dir / path
    return str(path)
