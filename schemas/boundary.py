"""The one boundary: a validated scene document becomes the renderer's frozen scene.

Loads the mesh, fills the light registers from the presets (semantics.md section 5), moves
lights into eye space, resolves defaults (camera framing, channel masks, the default stage) and
checks the bounds that need resolved values (coefficients from presets, mesh extent).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from renderer import builtins, gltf, load
from renderer import mesh as meshes
from renderer.errors import SceneError
from renderer.gx import presets
from renderer.images import decode_image
from renderer.scene import (
    Batch,
    Camera,
    Channel,
    ImageSettings,
    Light,
    Outline,
    Outputs,
    Stage,
    StageOp,
    Texgen,
    Texture,
)
from renderer.scene import Scene as RenderScene
from schemas import scene as doc
from schemas.scene import CHANNEL_NAMES, MAX_COEFFICIENT, stage_ops, stage_uses_texture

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
    if m.arrays is not None:
        a = m.arrays
        return meshes.from_arrays(a.positions, a.normals, a.colors, a.uvs, a.indices, limits)
    if m.glb is not None:
        data = load.decode_base64(m.glb, ("mesh", "glb"))
        return gltf.from_glb(data, limits=limits, options=options)
    if m.gltf is not None:
        return gltf.from_gltf(m.gltf, limits=limits, options=options)
    assert m.file is not None
    path = Path(m.file)
    if base_dir is not None and not path.is_absolute():
        path = base_dir / path
    return load.load_file(str(path), limits=limits, options=options)


def look_at(eye: F64, target: F64, up: F64) -> F64:
    f = target - eye
    f = f / np.linalg.norm(f)
    s = np.cross(f, up)
    s = s / np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_y_deg: float, aspect: float, near: float, far: float) -> F64:
    f = 1.0 / math.tan(math.radians(fov_y_deg) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = f / aspect, f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def orthographic(height: float, aspect: float, near: float, far: float) -> F64:
    m = np.eye(4)
    m[0, 0] = 2.0 / (height * aspect)
    m[1, 1] = 2.0 / height
    m[2, 2] = -2.0 / (far - near)
    m[2, 3] = -(far + near) / (far - near)
    return m


def make_camera(
    c: doc.Camera | None, mesh: meshes.Mesh, width: int, height: int, warnings: list[str]
) -> Camera:
    aspect = width / height
    if c is None:
        # api.md: target the bounding box centre, eye on +z at the distance that fits the
        # bounding sphere in fov_y; near and far hug the sphere.
        c0 = doc.Camera()
        eye, target, radius = load.frame(mesh, c0.fov_y)
        dist = float(np.linalg.norm(eye - target))
        near, far = _hugging(dist, radius)
        view = look_at(eye, target, np.array([0.0, 1.0, 0.0]))
        return Camera(view, perspective(c0.fov_y, aspect, near, far))
    if c.gltf is not None:
        return _file_camera(c.gltf, mesh, aspect, warnings)
    if c.framed:
        return _framed_camera(c, mesh, aspect)
    view = look_at(np.array(c.eye), np.array(c.target), np.array(c.up))
    if c.projection == "perspective":
        proj = perspective(c.fov_y, aspect, c.near, c.far)
    else:
        proj = orthographic(c.ortho_height, aspect, c.near, c.far)
    return Camera(view, proj)


def _toward_eye(azimuth: float, elevation: float) -> F64:
    """The unit vector from the target to the eye, in degrees about +y from +z towards +x and
    above the horizon."""
    az, el = math.radians(azimuth), math.radians(elevation)
    return np.array([math.sin(az) * math.cos(el), math.sin(el), math.cos(az) * math.cos(el)])


def _hugging(dist: float, radius: float) -> tuple[float, float]:
    """Near and far planes that hug a bounding sphere seen from `dist`."""
    return max(dist - 2.0 * radius, dist * 1e-3), dist + 2.0 * radius


def _framed_camera(c: doc.Camera, mesh: meshes.Mesh, aspect: float) -> Camera:
    """The automatic camera from (azimuth, elevation), fitted to the bounding box's corners
    (tighter than the bounding sphere of the camera-less default); lens fields as given."""
    azimuth, elevation = c.direction()
    az, el = math.radians(azimuth), math.radians(elevation)
    back = _toward_eye(azimuth, elevation)
    if abs(el) > math.radians(89.9):
        # looking straight down or up: the screen's top is the far side (-z for top)
        s = 1.0 if el > 0 else -1.0
        up = np.array([-math.sin(az) * s, 0.0, -math.cos(az) * s])
    else:
        up = np.array([0.0, 1.0, 0.0])
    lo, hi = mesh.bounds()
    center = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo) / 2) or 1.0
    basis = look_at(center + back, center, up)[:3, :3]  # rows: right, up, back
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    local = (corners - center) @ basis.T  # x right, y up, z towards the eye
    margin = 1.05
    given = c.model_fields_set
    if c.projection == "perspective":
        ty = math.tan(math.radians(c.fov_y) / 2)
        tx = ty * aspect
        need = local[:, 2] + np.maximum(np.abs(local[:, 0]) / tx, np.abs(local[:, 1]) / ty) * margin
        dist = max(float(need.max()), 1e-6)
        if dist <= radius * 1e-3:
            dist = radius / math.sin(math.radians(c.fov_y) / 2)
    else:
        dist = 2.0 * radius + 1.0
    hug_near, hug_far = _hugging(dist, radius)
    near = c.near if "near" in given else hug_near
    far = c.far if "far" in given else hug_far
    if near >= far:
        raise SceneError(("camera", "near"), f"near {near:g} must be less than far {far:g}")
    view = look_at(center + dist * back, center, up)
    if c.projection == "perspective":
        return Camera(view, perspective(c.fov_y, aspect, near, far))
    height = c.ortho_height
    if "ortho_height" not in given:
        extent = max(float(np.abs(local[:, 1]).max()), float(np.abs(local[:, 0]).max()) / aspect)
        height = 2.0 * extent * margin or 2.0
    return Camera(view, orthographic(height, aspect, near, far))


def _file_camera(index: int, mesh: meshes.Mesh, aspect: float, warnings: list[str]) -> Camera:
    """The glTF model's camera `index` at its node: it looks down its local -z with +y up
    (glTF 2.0 section 3.10); the image's own aspect wins over the file's aspectRatio."""
    if index >= len(mesh.cameras):
        raise SceneError(
            ("camera", "gltf"),
            f"the model has {len(mesh.cameras)} camera(s); there is no camera {index}",
        )
    cam = mesh.cameras[index]
    if cam is None:
        raise SceneError(("camera", "gltf"), f"no node of the model's scene places camera {index}")
    world = cam.world
    eye = world[:3, 3]
    forward = -world[:3, 2]
    up = world[:3, 1]
    if np.linalg.norm(forward) < 1e-12 or np.linalg.norm(np.cross(forward, up)) < 1e-12:
        raise SceneError(("camera", "gltf"), f"camera {index}'s node transform is degenerate")
    view = look_at(eye, eye + forward / np.linalg.norm(forward), up / np.linalg.norm(up))
    lo, hi = mesh.bounds()
    reach = float(np.linalg.norm((lo + hi) / 2 - eye) + np.linalg.norm(hi - lo))
    near = cam.znear if cam.znear > 0 else 1e-3 * max(reach, 1e-3)
    far = cam.zfar if cam.zfar is not None else max(reach * 2.0, near * 2.0)
    if far <= near:
        raise SceneError(("camera", "gltf"), f"camera {index} has zfar {far:g} <= znear {near:g}")
    if cam.projection == "perspective":
        if cam.aspect is not None and abs(cam.aspect - aspect) > 0.01 * aspect:
            warnings.append(
                f"camera {index} has aspectRatio {cam.aspect:g}; the image's {aspect:g} is used"
            )
        return Camera(view, perspective(math.degrees(cam.yfov), aspect, near, far))
    return Camera(view, orthographic(2.0 * cam.ymag, aspect, near, far))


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


def material_mesh(document: doc.Scene, mesh: meshes.Mesh) -> tuple[meshes.Mesh, list[Channel]]:
    """material_source "gltf": the pair's vertex colour input becomes the primitives' glTF
    material colours, and the channel reads it as a vertex colour, so the shader, the CPU
    reference and the dump all see one per-vertex value. A pair that also reads its vertex
    colour (COLOR_0 / COLOR_1) in another field cannot have both: that is refused by name."""
    n_lights = len(document.lights)
    channels: list[Channel] = []
    gltf_pairs: set[int] = set()
    for c, name in enumerate(CHANNEL_NAMES):
        ch: doc.Channel = getattr(document.channels, name)
        mask = tuple(sorted(ch.lights)) if ch.lights is not None else tuple(range(n_lights))
        source = ch.material_source
        if source == "gltf":
            gltf_pairs.add(c // 2)
            source = "vertex"
        channels.append(
            Channel(ch.lighting, source, ch.ambient_source, mask, ch.diffuse, ch.attenuation)
        )
    if not gltf_pairs:
        return mesh, channels
    for c, name in enumerate(CHANNEL_NAMES):
        ch = getattr(document.channels, name)
        if c // 2 not in gltf_pairs:
            continue
        for field in ("material_source", "ambient_source"):
            if getattr(ch, field) == "vertex" and (field == "material_source" or ch.lighting):
                raise SceneError(
                    ("channels", name, field),
                    f"reads pair {c // 2}'s vertex colour, which material_source gltf replaces "
                    "with the glTF material colour in this pair",
                )
    n = mesh.vertex_count
    white = np.full((n, 4), 255, np.uint8)
    # no glTF materials (a builtin, arrays): glTF's default material, white, times the colours
    matcol = mesh.material_colors
    if matcol is None:
        matcol = mesh.colors0 if mesh.colors0 is not None else white
    original1 = mesh.colors1 if mesh.colors1 is not None else mesh.colors0
    colors0 = matcol if 0 in gltf_pairs else mesh.colors0
    # pair 1 falls back to COLOR_0 (semantics.md section 2): keep what it read before
    colors1 = matcol if 1 in gltf_pairs else original1
    return replace(mesh, colors0=colors0, colors1=colors1), channels


def _sampled_pairs(document: doc.Scene) -> list[tuple[int, int]]:
    """(texgen, texture) of every stage that samples a texture."""
    return [(s.texgen, s.texture) for s in default_stages(document) if stage_uses_texture(s)]


def material_uvs(document: doc.Scene, mesh: meshes.Mesh) -> meshes.Mesh:
    """A texgen reading uv0 / uv1 for a material texture reads, instead, each primitive's own
    coordinates for that slot's texture (TEXCOORD_n and KHR_texture_transform, from the
    loader). uv0 or uv1 can serve one slot, or plain coordinates, in one scene: two demands on
    one set are refused by name."""
    slots = {t: tex.material for t, tex in enumerate(document.textures) if tex.material}
    if not slots:
        return mesh
    demands: dict[str, dict[str | None, int]] = {}
    for tg, t in _sampled_pairs(document):
        source = document.texgens[tg].source
        if source in ("uv0", "uv1"):
            demands.setdefault(source, {}).setdefault(slots.get(t), tg)
    changes: dict[str, Any] = {}
    for src, wanted in demands.items():
        if len(wanted) > 1:
            tg = max(wanted.values())
            names = ", ".join(f"{k or 'plain'} coordinates" for k in wanted)
            raise SceneError(
                ("texgens", tg, "source"),
                f"{src} would serve {names}; give each material slot a texgen of its own set",
            )
        (slot,) = wanted
        if slot is None:
            continue
        uv = dict(mesh.material_uv).get(slot)
        changes[src] = uv if uv is not None else np.zeros((mesh.vertex_count, 2))
    return replace(mesh, **changes) if changes else mesh


def make_batches(
    document: doc.Scene,
    mesh: meshes.Mesh,
    textures: tuple[Texture, ...],
    max_size: int,
    warnings: list[str],
) -> tuple[Batch, ...]:
    """Consecutive primitives of one material become one batch with that material's textures
    in the scene's material slots, its culling (image.cull "material") and its alpha mode.
    Nothing to batch (no glTF primitives, or nothing that differs by material): ()."""
    if not mesh.primitives:
        return ()
    slots = {t: tex.material for t, tex in enumerate(document.textures) if tex.material}
    cull = document.image.cull
    materials = mesh.materials

    def material(i: int | None) -> meshes.Material:
        return materials[i] if i is not None else meshes.DEFAULT_MATERIAL

    used = {p.material for p in mesh.primitives}
    alpha = any(material(i).alpha_mode != "OPAQUE" for i in used)
    if not slots and cull != "material" and not alpha:
        return ()
    if alpha and document.accuracy == "reference" and document.lighting_rate == "pixel":
        warnings.append(
            "reference accuracy at the pixel rate shades the nearest surface only: BLEND "
            "materials are drawn opaque, and MASK pixels below the cutoff show the background"
        )
    decoded: dict[tuple[int, str, str, int], Texture] = {}

    def slot_texture(t: int, mat: meshes.Material) -> Texture:
        ref = mat.texture(slots[t])
        if ref is None:
            return textures[t]  # white
        tex = document.textures[t]
        ident = (ref.image, ref.filter, ref.wrap, t)
        if ident not in decoded:
            loc = ("textures", t, "material")
            if ref.image >= len(mesh.images) or not mesh.images[ref.image]:
                raise SceneError(loc, f"the model's image {ref.image} is not embedded")
            texels = decode_image(mesh.images[ref.image], loc, max_size)
            decoded[ident] = Texture(
                np.ascontiguousarray(texels), ref.filter or tex.filter, ref.wrap, tex.texel_rule
            )
        return decoded[ident]

    batches: list[Batch] = []
    groups: list[list[meshes.Primitive]] = []
    for prim in mesh.primitives:
        if groups and groups[-1][-1].material == prim.material:
            groups[-1].append(prim)
        else:
            groups.append([prim])
    for group in groups:
        mat = material(group[0].material)
        first, last = group[0], group[-1]
        own = tuple(slot_texture(t, mat) if t in slots else tex for t, tex in enumerate(textures))
        batches.append(
            Batch(
                first_triangle=first.first_triangle,
                triangle_count=last.first_triangle + last.triangle_count - first.first_triangle,
                first_vertex=first.first_vertex,
                vertex_count=last.first_vertex + last.vertex_count - first.first_vertex,
                textures=own,
                cull=("none" if mat.double_sided else "back") if cull == "material" else cull,
                alpha=mat.alpha_mode.lower(),  # type: ignore[arg-type]
                cutoff=mat.alpha_cutoff,
            )
        )
    return tuple(batches)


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
    mesh = material_uvs(document, mesh)
    batches = make_batches(document, mesh, textures, max_texture_size, warnings)
    r = document.registers

    def rgba(v: list[int]) -> tuple[int, int, int, int]:
        return (v[0], v[1], v[2], v[3])

    texgens = tuple(
        Texgen(t.source, (_vec(t.matrix[0]), _vec(t.matrix[1]))) for t in document.texgens
    )
    out = document.outputs
    return RenderScene(
        mesh=mesh,
        camera=camera,
        # "material" culls per batch; a mesh without materials has glTF's default (one-sided)
        image=ImageSettings(
            img.width,
            img.height,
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
            Outline(rgba(document.outline.color), document.outline.width)
            if document.outline is not None
            else None
        ),
    )


def frame_cameras(document: doc.Scene, mesh: meshes.Mesh) -> list[Camera] | None:
    """The cameras of a request with several frames (views, turntable), or None."""
    img = document.image
    warnings: list[str] = []
    if document.views is not None:
        return [make_camera(v, mesh, img.width, img.height, warnings) for v in document.views]
    t = document.turntable
    if t is None:
        return None
    lens = document.camera or doc.Camera()
    aspect = img.width / img.height
    eye, center, radius = load.frame(mesh, lens.fov_y)  # the camera-less default's fit
    if lens.projection == "perspective":
        dist = float(np.linalg.norm(eye - center))
    else:
        dist = 2.0 * radius + 1.0
    near, far = _hugging(dist, radius)
    out = []
    for i in range(t.frames):
        back = _toward_eye(t.azimuth + 360.0 * i / t.frames, t.elevation)
        view = look_at(center + dist * back, center, np.array([0.0, 1.0, 0.0]))
        if lens.projection == "perspective":
            proj = perspective(lens.fov_y, aspect, near, far)
        else:
            height = lens.ortho_height if "ortho_height" in lens.model_fields_set else 2.2 * radius
            proj = orthographic(height, aspect, near, far)
        out.append(Camera(view, proj))
    return out


def frame_scenes(base: RenderScene, document: doc.Scene) -> list[RenderScene]:
    """One renderer scene a frame: the base scene (mesh, textures, batches decoded once) with
    each frame's camera and its lights moved into that camera's eye space. One frame for a
    request without views or turntable."""
    cameras = frame_cameras(document, base.mesh)
    if cameras is None:
        return [base]
    return [
        replace(
            base,
            camera=cam,
            lights=tuple(make_light(i, light, cam.view) for i, light in enumerate(document.lights)),
        )
        for cam in cameras
    ]
