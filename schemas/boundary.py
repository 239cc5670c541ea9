"""The one boundary: a validated scene document becomes the renderer's plain inputs
(renderer.assemble.Inputs), once; renderer/assemble.py then loads the mesh, fits every frame's
camera and builds the frozen scenes, so the request goes down once.

Here the light registers are filled from the presets (semantics.md section 5), defaults are
resolved (the camera asked for, channel masks, the default stage) and the bounds that need
resolved values are checked (coefficients from presets).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from renderer import assemble, gltf, load
from renderer import mesh as meshes
from renderer.assemble import DEFAULT_TEXTURE_SIZE, Inputs, LightInput, Source, TextureInput
from renderer.errors import SceneError
from renderer.finish import Finish
from renderer.gx import presets
from renderer.scene import (
    ImageSettings,
    Light,
    Outline,
    Outputs,
    Shadows,
    SheetLayout,
    Stage,
    StageOp,
    Texgen,
)
from renderer.scene import Scene as RenderScene
from schemas import scene as doc
from schemas.base import CHANNEL_NAMES, MAX_COEFFICIENT
from schemas.cameras import camera_input, direction_inputs
from schemas.materials import channels_of, uv_slots
from schemas.scene import stage_ops, stage_uses_texture

__all__ = ["DEFAULT_TEXTURE_SIZE", "inputs_of", "request_scenes", "to_render_scene"]

Vec3 = tuple[float, float, float]
RGBA = tuple[int, int, int, int]


def gltf_options(document: doc.Scene) -> gltf.GltfOptions:
    """What the scene asks of the glTF loader."""
    weights = document.mesh.morph_weights or {}
    anim = document.animation
    return gltf.GltfOptions(
        morph_weights={int(k): tuple(v) for k, v in weights.items()},
        animation=(anim.index, anim.time) if anim is not None else None,
        clip_name=anim.name if anim is not None else None,
        # in place holds the root at the first sampled time (gltf.poses sets it); one time
        # alone is already where it is held
        hold_root_at=anim.time if anim is not None and anim.in_place and anim.sampling() else None,
        material_colors=any(
            getattr(document.channels, name).material_source == "gltf" for name in CHANNEL_NAMES
        ),
        material_slots=frozenset(t.material for t in document.textures if t.material),
        scene=document.mesh.scene,
    )


def mesh_source(
    m: doc.Mesh,
    options: gltf.GltfOptions,
    *,
    base_dir: Path | None = None,
    glb: bytes | None = None,
    mesh: meshes.Mesh | None = None,
) -> Source:
    """Where the mesh comes from: the field's, or an uploaded .glb (a multipart part or a
    stored model's bytes), or a mesh decoded already."""
    if mesh is not None:
        return Source(mesh=mesh, options=options)
    if glb is not None:
        return Source(glb=glb, glb_field="mesh", options=options)
    if m.builtin is not None:
        return Source(builtin=m.builtin, detail=m.detail, options=options)
    if m.model is not None:
        raise SceneError(
            ("mesh", "model"),
            "a stored model is rendered by the service that stored it: toonlit render --server "
            "URL (or send the .glb itself)",
        )
    if m.arrays is not None:
        a = m.arrays
        return Source(arrays=(a.positions, a.normals, a.colors, a.uvs, a.indices), options=options)
    if m.glb is not None:
        return Source(glb=load.decode_base64(m.glb, ("mesh", "glb")), options=options)
    if m.gltf is not None:
        return Source(gltf=m.gltf, options=options)
    return Source(file=_model_file(m, base_dir), options=options)


def _vec(v: list[float]) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


def light_input(i: int, light: doc.Light) -> LightInput:
    """The light with its coefficients from the presets (or given), checked against the bound
    on |a_i| and |k_i| (semantics.md section 9)."""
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
    return LightInput(
        light.kind,
        color,
        None if light.position is None else _vec(light.position),
        None if light.direction is None else _vec(light.direction),
        light.space == "world",
        a,
        k,
        _shadows(light),
    )


def _shadows(light: doc.Light) -> Shadows | None:
    opts = light.shadow_options()
    return None if opts is None else Shadows(opts.size, opts.pcf, opts.bias)


def make_light(i: int, light: doc.Light, view: NDArray[np.float64]) -> Light:
    """The light's registers in the eye space of `view`."""
    return assemble.eye_light(light_input(i, light), view)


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


def texture_input(t: int, tex: doc.Texture) -> TextureInput:
    png = None if tex.png is None else load.decode_base64(tex.png, ("textures", t, "png"))
    return TextureInput(
        tex.filter,
        tex.wrap,
        tex.texel_rule,
        rows=None if tex.rows is None else np.array(tex.rows, dtype=np.uint8),
        png=png,
        mesh_image=tex.mesh_image,
        material=tex.material,
    )


def _notes(document: doc.Scene) -> tuple[str, ...]:
    """The warnings the document alone gives."""
    notes = []
    shades_nearest = document.accuracy == "reference" and document.lighting_rate == "pixel"
    if document.outline is not None and shades_nearest:
        notes.append("outline is not drawn at the reference pixel rate (a CPU-shaded frame)")
    if document.image.samples > 1 and shades_nearest:
        notes.append(
            "image.samples is not applied at the reference pixel rate (the CPU shades one "
            "point a pixel)"
        )
    return tuple(notes)


def _rgba(v: list[int]) -> RGBA:
    return (v[0], v[1], v[2], v[3])


def inputs_of(
    document: doc.Scene,
    *,
    base_dir: Path | None = None,
    glb: bytes | None = None,
    mesh: meshes.Mesh | None = None,
    max_texture_size: int = DEFAULT_TEXTURE_SIZE,
) -> Inputs:
    """The document as the renderer's plain inputs. `glb` is an uploaded model (a multipart
    part), `mesh` one decoded already (with `gltf_options(document)`); `base_dir` resolves the
    command line's `mesh.file`."""
    img = document.image
    stages = default_stages(document)
    channels, gltf_pairs = channels_of(document)
    slots = uv_slots(document, stages)
    views, turntable = direction_inputs(document)
    r = document.registers
    out = document.outputs
    # pixel art draws `downscale` times larger and reduces after the draw (renderer.finish)
    scale = document.downscale()
    sheet = None
    anim_times = document.animation is not None and document.animation.sampling()
    forward = document.model.azimuth() if document.model is not None else 0.0
    if document.sheet is not None:
        pivots = {"center": (0.5, 0.5), "bottom_center": (0.5, 1.0), "ground": (0.5, 0.5)}
        p = document.sheet.pivot
        given = "pivot" in document.sheet.model_fields_set
        sheet = SheetLayout(
            document.sheet.columns,
            document.sheet.padding,
            document.sheet.trim,
            pivots[p] if isinstance(p, str) else (p[0], p[1]),
            document.sheet.fps,
            ground=p == "ground" or (not given and anim_times),
            forward=forward,
            max_size=document.sheet.max_size,
            maps=tuple(document.sheet.maps),
        )
    elif anim_times or forward:
        # the default of a request of animation times; a model that faces elsewhere
        sheet = SheetLayout(ground=anim_times, forward=forward)
    anim = document.animation
    times = assemble.Times()
    if anim is not None:
        times = assemble.Times(
            anim.time,
            tuple(anim.times) if anim.times is not None else None,
            anim.frames,
            None
            if anim.clips is None
            else tuple(
                assemble.ClipTimes(
                    c.name,
                    c.index or 0,
                    tuple(c.times) if c.times is not None else None,
                    c.frames,
                )
                for c in anim.clips
            ),
        )
    return Inputs(
        source=mesh_source(
            document.mesh, gltf_options(document), base_dir=base_dir, glb=glb, mesh=mesh
        ),
        # "material" culls per batch; a mesh without materials has glTF's default (one-sided)
        image=ImageSettings(
            img.width * scale,
            img.height * scale,
            _rgba(img.background),
            "back" if img.cull == "material" else img.cull,
            img.samples,
        ),
        cull=img.cull,
        camera=camera_input(document.camera, img.height),
        views=views,
        turntable=turntable,
        lights=()
        if document.gltf_lights
        else tuple(light_input(i, light) for i, light in enumerate(document.lights)),
        gltf_lights=document.gltf_lights,
        open_masks=tuple(getattr(document.channels, name).lights is None for name in CHANNEL_NAMES),
        channels=(channels[0], channels[1], channels[2], channels[3]),
        gltf_pairs=gltf_pairs,
        uv_slots=slots,
        material=(_rgba(r.material0), _rgba(r.material1)),
        ambient=(_rgba(r.ambient0), _rgba(r.ambient1)),
        texgens=tuple(
            Texgen(t.source, (_vec(t.matrix[0]), _vec(t.matrix[1]))) for t in document.texgens
        ),
        textures=tuple(texture_input(t, tex) for t, tex in enumerate(document.textures)),
        stages=tuple(_stage(s) for s in stages),
        accuracy=document.accuracy,
        lighting_rate=document.lighting_rate,
        outputs=Outputs(tuple(out.images), out.vertices, out.vertex_detail),
        outline=(
            Outline(
                _rgba(document.outline.rgba()),
                document.outline.width * scale,  # the same width in the answer's pixels
                document.outline.method,
                document.outline.crease_angle,
                document.outline.inner,
                document.outline.width_by_depth,
                document.outline.color == "material",
            )
            if document.outline is not None and document.outline.method != "silhouette"
            else None
        ),
        finish=finish_of(document),
        sheet=sheet,
        notes=_notes(document),
        times=times,
        shared=document.shared_framing(),
        max_texture_size=max_texture_size,
    )


def to_render_scene(
    document: doc.Scene,
    *,
    base_dir: Path | None = None,
    limits: meshes.MeshLimits | None = None,
    mesh: meshes.Mesh | None = None,
    max_texture_size: int = DEFAULT_TEXTURE_SIZE,
) -> RenderScene:
    """The frozen renderer scene of the document's one pose at its own camera."""
    inputs = inputs_of(document, base_dir=base_dir, mesh=mesh, max_texture_size=max_texture_size)
    return assemble.scene(inputs, assemble.load_mesh(inputs.source, limits))


def finish_of(document: doc.Scene) -> Finish | None:
    """The finish after the draw: pixel art's reduction, binary alpha and palette, and the
    silhouette outline (drawn on the reduced image)."""
    art, line = document.pixel_art, document.outline
    ring = None
    if line is not None and line.method == "silhouette":
        c = line.rgba()
        ring = ((c[0], c[1], c[2], c[3]), max(1, round(line.width)))
    if art is None and ring is None:
        return None
    return Finish(
        downscale=art.downscale if art is not None else 1,
        alpha_threshold=art.alpha_threshold if art is not None else None,
        palette=art.palette if art is not None and isinstance(art.palette, int) else 0,
        silhouette=ring,
        fixed_palette=tuple((c[0], c[1], c[2]) for c in art.palette)
        if art is not None and isinstance(art.palette, list)
        else (),
    )


def request_scenes(
    document: doc.Scene,
    *,
    base_dir: Path | None = None,
    limits: meshes.MeshLimits | None = None,
    glb: bytes | None = None,
    mesh: meshes.Mesh | None = None,
    max_texture_size: int = DEFAULT_TEXTURE_SIZE,
) -> list[RenderScene]:
    """Every frame of the request (renderer.assemble.frames): directions by animation times,
    direction-major. `glb` is an uploaded model (a multipart part)."""
    inputs = inputs_of(
        document, base_dir=base_dir, glb=glb, mesh=mesh, max_texture_size=max_texture_size
    )
    return assemble.frames(inputs, limits)


def _model_file(m: doc.Mesh, base_dir: Path | None) -> str:
    """The command line's `mesh.file`, relative to the scene file's folder."""
    assert m.file is not None  # the one mesh source left
    path = Path(m.file)
    if base_dir is not None and not path.is_absolute():
        path = base_dir / path
    return str(path)
