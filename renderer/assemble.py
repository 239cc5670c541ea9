"""The request goes down once: the plain inputs that schemas/boundary.py makes of a validated
document become the renderer's frozen scenes, a frame each.

Here the mesh is loaded (or, for several animation times, the glTF opened once and posed once a
time), every frame's camera is fitted (renderer/framing.py) to the model's bounds or to the
union of every pose's bounds (shared framing), lights move into each camera's eye space, and
the textures and the material batches are built.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from renderer import builtins, framing, gltf, load, materials
from renderer import mesh as meshes
from renderer.errors import MeshError, SceneError
from renderer.finish import Finish
from renderer.framing import look_at, orthographic, perspective, placed
from renderer.gltf import GltfOptions
from renderer.gltf import lights as file_lights
from renderer.gx import presets
from renderer.images import decode_image
from renderer.scene import (
    Camera,
    Channel,
    ImageSettings,
    Light,
    Outline,
    Outputs,
    Scene,
    Shadows,
    SheetLayout,
    Stage,
    Texgen,
    Texture,
)

F64 = NDArray[np.float64]
CHANNEL_KEYS = ("color0", "alpha0", "color1", "alpha1")
Vec3 = tuple[float, float, float]
RGBA = tuple[int, int, int, int]
WHITE_TEXEL = np.full((1, 1, 4), 255, dtype=np.uint8)
DEFAULT_TEXTURE_SIZE = 4096  # TOONLIT_MAX_TEXTURE_SIZE: the Milk Truck and Damaged Helmet use 2048


@dataclass(frozen=True, eq=False)
class Source:
    """Where the mesh comes from: one of a builtin, arrays, .glb bytes, a glTF document, a
    file (the command line's), or a mesh decoded already (a stored model)."""

    builtin: str | None = None
    detail: int = 0
    arrays: tuple[Any, Any, Any, Any, Any] | None = None  # positions, normals, colors, uvs, indices
    glb: bytes | None = None
    glb_field: str = "glb"  # the field errors name: "glb", or "mesh" for an uploaded part
    gltf: dict[str, Any] | None = None
    file: str | None = None
    mesh: meshes.Mesh | None = None
    options: GltfOptions = field(default_factory=GltfOptions)


@dataclass(frozen=True)
class CameraInput:
    """One camera as asked for: `auto` (api.md's default three-quarter-less front fit),
    `gltf` (the model's camera `index`), `framed` (a direction fitted to the bounds with the
    `lens` values given) or `placed` (eye, target, up with concrete lens values)."""

    kind: Literal["auto", "gltf", "framed", "placed"]
    lens: framing.Lens = field(default_factory=framing.Lens)
    index: int = 0
    azimuth: float = 0.0
    elevation: float = 0.0
    eye: Vec3 = (0.0, 0.0, 0.0)
    target: Vec3 = (0.0, 0.0, 0.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    near: float = 0.0
    far: float = 0.0


@dataclass(frozen=True)
class Turntable:
    frames: int
    azimuth: float
    elevation: float
    lens: framing.Lens


@dataclass(frozen=True)
class LightInput:
    """A light with its coefficients resolved (semantics.md section 5), before the move into
    eye space: `world` lights are moved by the view, eye-space ones are taken as given."""

    kind: Literal["point", "spot", "directional", "specular"]
    color: RGBA
    position: Vec3 | None
    direction: Vec3 | None
    world: bool
    a: Vec3
    k: Vec3
    shadows: Shadows | None = None


@dataclass(frozen=True, eq=False)
class TextureInput:
    """One texture: texels given (`rows`), a PNG to decode, the mesh's embedded image, or a
    material slot (each batch fills it; white where a material has none)."""

    filter: Literal["nearest", "linear"]
    wrap: Literal["clamp", "repeat", "mirror"]
    texel_rule: Literal["seed", "gl"]
    rows: NDArray[np.uint8] | None = None
    png: bytes | None = None
    mesh_image: int | None = None
    material: str | None = None


@dataclass(frozen=True)
class Times:
    """Animation times: one (`time`, or None without animation), or several (`times`, or
    `frames` samples over the clip)."""

    time: float | None = None
    times: tuple[float, ...] | None = None
    frames: int | None = None
    clips: tuple[ClipTimes, ...] | None = None  # animation.clips: several clips, one sheet

    def several(self) -> bool:
        return self.times is not None or self.frames is not None or self.clips is not None


@dataclass(frozen=True)
class ClipTimes:
    """One clip of animation.clips: by glTF name or index, its times or N frames over it."""

    name: str | None = None
    index: int = 0
    times: tuple[float, ...] | None = None
    frames: int | None = None


@dataclass(frozen=True, eq=False)
class Inputs:
    """Everything a request's frames are built from, with no reference to the document."""

    source: Source
    image: ImageSettings  # drawn size (pixel art draws larger); cull "material" is "back" here
    cull: Literal["none", "back", "front", "material"]
    camera: CameraInput
    views: tuple[CameraInput, ...] | None
    turntable: Turntable | None
    lights: tuple[LightInput, ...]
    channels: tuple[Channel, Channel, Channel, Channel]
    gltf_pairs: frozenset[int]  # pairs whose material colour is the glTF material's
    uv_slots: Mapping[str, str]  # uv0 / uv1 -> the material slot it serves
    material: tuple[RGBA, RGBA]
    ambient: tuple[RGBA, RGBA]
    texgens: tuple[Texgen, ...]
    textures: tuple[TextureInput, ...]
    stages: tuple[Stage, ...]
    accuracy: Literal["hardware", "reference", "fast"]
    lighting_rate: Literal["vertex", "pixel"]
    outputs: Outputs
    outline: Outline | None
    finish: Finish | None
    sheet: SheetLayout | None
    notes: tuple[str, ...]  # warnings the document alone gives
    times: Times = field(default_factory=Times)
    # the file's lights (KHR_lights_punctual) instead of `lights`; the channels whose mask was
    # not given take every one of them
    gltf_lights: bool = False
    open_masks: tuple[bool, ...] = (True, True, True, True)
    shared: bool = False  # one framing for every frame (the union of the poses' bounds)
    max_texture_size: int = DEFAULT_TEXTURE_SIZE


def load_mesh(source: Source, limits: meshes.MeshLimits | None = None) -> meshes.Mesh:
    if source.mesh is not None:
        return source.mesh
    if source.builtin is not None:
        return builtins.builtin(source.builtin, source.detail, limits)
    if source.arrays is not None:
        return meshes.from_arrays(*source.arrays, limits)
    if source.glb is not None:
        return gltf.from_glb(
            source.glb, limits=limits, source=source.glb_field, options=source.options
        )
    if source.gltf is not None:
        return gltf.from_gltf(source.gltf, limits=limits, options=source.options)
    assert source.file is not None
    return load.load_file(source.file, limits=limits, options=source.options)


def open_model(source: Source, limits: meshes.MeshLimits | None = None) -> gltf.Gltf:
    """The glTF model, opened once for several poses."""
    from renderer.gltf.container import parse_glb

    if source.glb is not None:
        doc_, binary = parse_glb(source.glb)
        return gltf.open_gltf(doc_, binary, limits=limits, source=source.glb_field)
    if source.gltf is not None:
        return gltf.open_gltf(source.gltf, limits=limits)
    assert source.file is not None
    return load.open_file(source.file, limits=limits)


def eye_light(light: LightInput, view: F64) -> Light:
    """The light's registers in the eye space of `view`."""
    pos = None if light.position is None else np.array(light.position, dtype=np.float64)
    direction = None if light.direction is None else np.array(light.direction, dtype=np.float64)
    if light.world:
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
    return Light(light.kind, light.color, P, D, light.a, light.k, light.shadows)


def _vec(v: F64) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


def make_camera(
    c: CameraInput, mesh: meshes.Mesh, aspect: float, warnings: list[str], box: framing.Box
) -> Camera:
    """The camera; automatic ones fit `box`."""
    if c.kind == "auto":
        # api.md: target the bounding box centre, eye on +z at the distance that fits the
        # bounding sphere in fov_y; near and far hug the sphere.
        return framing.default_camera(box, aspect, c.lens.fov_y)
    if c.kind == "gltf":
        return _file_camera(c.index, mesh, aspect, warnings)
    if c.kind == "framed":
        return framing.framed_camera(box, c.azimuth, c.elevation, c.lens, aspect)
    eye, target, up = np.array(c.eye), np.array(c.target), np.array(c.up)
    view = look_at(eye, target, up)
    if c.lens.projection == "perspective":
        proj = perspective(c.lens.fov_y, aspect, c.near, c.far)
    else:
        assert c.lens.ortho_height is not None
        proj = orthographic(c.lens.ortho_height, aspect, c.near, c.far)
    return Camera(view, proj, placed(eye, target, up))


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


def direction_cameras(inputs: Inputs, mesh: meshes.Mesh, box: framing.Box) -> list[Camera] | None:
    """The cameras of a request with several directions (views, turntable), or None;
    automatic ones fit `box`."""
    aspect = inputs.image.width / inputs.image.height
    if inputs.views is not None:
        return [make_camera(v, mesh, aspect, [], box) for v in inputs.views]
    t = inputs.turntable
    if t is None:
        return None
    return framing.turntable_cameras(box, t.frames, t.azimuth, t.elevation, t.lens, aspect)


def make_texture(t: int, tex: TextureInput, mesh: meshes.Mesh, max_size: int) -> Texture:
    if tex.material is not None:
        # each batch brings its own image for this slot (make_batches); white where none
        return Texture(WHITE_TEXEL, tex.filter, tex.wrap, tex.texel_rule)
    if tex.rows is not None:
        texels = tex.rows
    elif tex.png is not None:
        texels = decode_image(tex.png, ("textures", t, "png"))
    else:
        assert tex.mesh_image is not None
        if tex.mesh_image >= len(mesh.images) or not mesh.images[tex.mesh_image]:
            raise SceneError(
                ("textures", t, "mesh_image"),
                f"the mesh has no embedded image {tex.mesh_image} (it has {len(mesh.images)})",
            )
        texels = decode_image(mesh.images[tex.mesh_image], ("textures", t, "mesh_image"), max_size)
    return Texture(np.ascontiguousarray(texels), tex.filter, tex.wrap, tex.texel_rule)


def scene_lights(inputs: Inputs, mesh: meshes.Mesh, warnings: list[str]) -> tuple[LightInput, ...]:
    """The request's lights: its own, or with gltf_lights the file's (renderer/gltf/lights.py)."""
    if not inputs.gltf_lights:
        return inputs.lights
    lo, hi = mesh.bounds()
    gx = file_lights.to_gx(mesh.lights, (lo + hi) / 2, warnings)
    if not gx:
        warnings.append("gltf_lights: the model places no KHR_lights_punctual light")
    return tuple(
        LightInput(g.kind, g.color, g.position, g.direction, True, g.a, g.k)  # type: ignore[arg-type]
        for g in gx
    )


def _masks(inputs: Inputs, n: int) -> tuple[Channel, Channel, Channel, Channel]:
    """The channels with the file's n lights: open masks take all, given ones are checked."""
    if not inputs.gltf_lights:
        return inputs.channels
    out = []
    for c, (ch, open_) in enumerate(zip(inputs.channels, inputs.open_masks, strict=True)):
        if open_:
            ch = replace(ch, lights=tuple(range(n)))
        for k, i in enumerate(ch.lights):
            if i >= n:
                raise SceneError(
                    ("channels", CHANNEL_KEYS[c], "lights", k),
                    f"light {i} is not among the model's {n} light(s) (gltf_lights)",
                )
        out.append(ch)
    return (out[0], out[1], out[2], out[3])


def scene(inputs: Inputs, mesh: meshes.Mesh) -> Scene:
    """The frozen scene of one pose, at the request's own camera (fitted to the mesh)."""
    return _posed(inputs, mesh)[0]


def _posed(inputs: Inputs, mesh: meshes.Mesh) -> tuple[Scene, tuple[LightInput, ...]]:
    """scene(), and the pose's lights before the move into eye space: with gltf_lights their
    fits are made here once and serve every direction of the pose."""
    warnings = list(mesh.warnings)
    aspect = inputs.image.width / inputs.image.height
    camera = make_camera(inputs.camera, mesh, aspect, warnings, mesh.bounds())
    if mesh.cameras and inputs.camera.kind != "gltf":
        warnings.append(
            f'the model has {len(mesh.cameras)} camera(s), not used; camera: {{"gltf": N}} uses one'
        )
    warnings.extend(inputs.notes)
    if mesh.lights and not inputs.gltf_lights:
        warnings.append(
            f"the model has {len(mesh.lights)} light(s), not used; gltf_lights: true uses them"
        )
    light_inputs = scene_lights(inputs, mesh, warnings)
    channels = _masks(inputs, len(light_inputs))
    lights = tuple(eye_light(light, camera.view) for light in light_inputs)
    size = inputs.max_texture_size
    textures = tuple(make_texture(t, tex, mesh, size) for t, tex in enumerate(inputs.textures))
    mesh = materials.material_colors(mesh, inputs.gltf_pairs)
    mesh = materials.slot_uvs(mesh, inputs.uv_slots)
    slots = {t: tex.material for t, tex in enumerate(inputs.textures) if tex.material}
    shades_nearest = inputs.accuracy == "reference" and inputs.lighting_rate == "pixel"
    batches = materials.make_batches(
        mesh, textures, slots, inputs.cull, shades_nearest, size, warnings
    )
    built = Scene(
        sheet=inputs.sheet,
        mesh=mesh,
        camera=camera,
        image=inputs.image,
        lights=lights,
        channels=channels,
        material=inputs.material,
        ambient=inputs.ambient,
        texgens=inputs.texgens,
        textures=textures,
        stages=inputs.stages,
        accuracy=inputs.accuracy,
        lighting_rate=inputs.lighting_rate,
        outputs=inputs.outputs,
        warnings=tuple(warnings),
        batches=batches,
        outline=inputs.outline,
        finish=inputs.finish,
        linear_pairs=tuple(sorted(inputs.gltf_pairs)),
    )
    return built, light_inputs


def directions(
    inputs: Inputs,
    base: Scene,
    lights: tuple[LightInput, ...],
    box: framing.Box | None = None,
    time: float | None = None,
    ground: NDArray[np.float64] | None = None,
) -> list[Scene]:
    """One scene a direction: the base scene (mesh, textures, batches built once) with each
    direction's camera, fitted to `box` (default: the mesh's bounds), and its `lights` moved
    into that camera's eye space. One frame for a request without views or turntable (with `box`,
    its own camera fitted to the box). With a `ground` point (the sheet's ground pivot) the
    cameras frame a box about the vertical axis through it, so that a turntable orbits it, and
    each frame's pivot is its projection."""
    fit = box if box is not None else base.mesh.bounds()
    cameras = direction_cameras(inputs, base.mesh, _about(fit, ground))
    if cameras is None:
        if box is None:
            return [replace(base, time=time, framed=_box(fit), pivot=_pivot(ground, base.camera))]
        aspect = inputs.image.width / inputs.image.height
        cameras = [make_camera(inputs.camera, base.mesh, aspect, [], _about(box, ground))]
    return [
        replace(
            base,
            camera=cam,
            lights=tuple(eye_light(light, cam.view) for light in lights),
            direction=d,
            time=time,
            framed=_box(fit),
            pivot=_pivot(ground, cam),
        )
        for d, cam in enumerate(cameras)
    ]


def ground_point(
    inputs: Inputs, first: meshes.Mesh, boxes: list[framing.Box]
) -> NDArray[np.float64] | None:
    """The sheet's ground pivot, when it has one: under the root node of the first pose (its
    world x and z; held there with in_place), else under the centre of the bounds, on the
    lowest point of every pose (the ground a standing character's feet touch)."""
    if inputs.sheet is None or not inputs.sheet.ground:
        return None
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)
    if first.root is not None:
        x, z = first.root[0], first.root[2]
    else:
        x, z = (lo[0] + hi[0]) / 2, (lo[2] + hi[2]) / 2
    return np.array([x, lo[1], z], np.float64)


def _about(box: framing.Box, ground: NDArray[np.float64] | None) -> framing.Box:
    """The box, widened to be symmetric about the vertical axis through `ground`: cameras
    fitted to it look at that axis."""
    if ground is None:
        return box
    lo, hi = box
    hx = max(abs(float(lo[0] - ground[0])), abs(float(hi[0] - ground[0])))
    hz = max(abs(float(lo[2] - ground[2])), abs(float(hi[2] - ground[2])))
    return (
        np.array([ground[0] - hx, lo[1], ground[2] - hz]),
        np.array([ground[0] + hx, hi[1], ground[2] + hz]),
    )


def _pivot(ground: NDArray[np.float64] | None, cam: Camera) -> tuple[float, float] | None:
    """Where `ground` falls in the frame, as fractions of the image from its top left."""
    if ground is None:
        return None
    clip = cam.projection @ cam.view @ np.array([*ground, 1.0])
    if clip[3] <= 0:
        return None
    x, y = clip[0] / clip[3], clip[1] / clip[3]
    return float(x * 0.5 + 0.5), float(0.5 - y * 0.5)


def _box(box: framing.Box) -> tuple[tuple[float, ...], tuple[float, ...]]:
    return tuple(float(x) for x in box[0]), tuple(float(x) for x in box[1])


def clip_of(inputs: Inputs, mesh: meshes.Mesh, options: Any = None) -> str | None:
    """The name of the clip a request samples (None without animation)."""
    t = inputs.times
    if not t.several() and t.time is None:
        return None
    options = options if options is not None else getattr(inputs.source, "options", None)
    if getattr(options, "clip_name", None):
        return str(options.clip_name)
    anim = getattr(options, "animation", None)
    index = anim[0] if anim is not None else 0
    return mesh.clips[index] if 0 <= index < len(mesh.clips) else None


def frames(inputs: Inputs, limits: meshes.MeshLimits | None = None) -> list[Scene]:
    """Every frame of the request: directions (views, a turntable, or the one camera) by
    animation times, direction-major (a sheet's rows are directions, its columns times). With
    several times the model is read and decoded once and posed once a time
    (renderer.gltf.scene.poses); with shared framing every frame's camera fits the union of the
    poses' bounds."""
    t = inputs.times
    if not t.several():
        base, lights = _posed(inputs, load_mesh(inputs.source, limits))
        base = replace(base, clip=clip_of(inputs, base.mesh))
        box = base.mesh.bounds() if inputs.shared else None
        ground = ground_point(inputs, base.mesh, [base.mesh.bounds()])
        return directions(inputs, base, lights, box, t.time, ground)
    g = open_model(inputs.source, limits)
    clips = t.clips or (ClipTimes(times=t.times, frames=t.frames),)
    # each clip's index in clips, name, posed scenes, times and where its root is held
    runs: list[
        tuple[
            int,
            str | None,
            list[tuple[Scene, tuple[LightInput, ...]]],
            list[float],
            tuple[int, float] | None,
        ]
    ] = []
    for k, clip in enumerate(clips):
        options = inputs.source.options
        if t.clips is not None:
            try:
                options = gltf.resolve_clip(
                    g, replace(options, animation=(clip.index, 0.0), clip_name=clip.name)
                )
            except MeshError as e:  # the 422 names this clip's field
                raise SceneError(("animation", "clips", k, "name"), e.msg) from None
            if k and runs[0][4] is not None:
                options = replace(options, hold_clip=runs[0][4])
            index = options.animation[0] if options.animation is not None else 0
            if not 0 <= index < len(g.items("animations")):
                n = len(g.items("animations"))
                raise SceneError(
                    ("animation", "clips", k, "index"),
                    f"the model has {n} animation(s); there is no clip {index}",
                )
        posed, times = gltf.poses(
            g,
            limits,
            options,
            times=list(clip.times) if clip.times is not None else None,
            frames=clip.frames,
        )
        bases = [_posed(inputs, m) for m in posed]
        name = clip_of(inputs, bases[0][0].mesh, options)
        runs.append((k, name, bases, times, _held(options, times)))
    _unique_clips([r[1] for r in runs])
    every = [b for r in runs for b in r[2]]
    box = framing.union([b.mesh.bounds() for b, _ in every]) if inputs.shared else None
    ground = ground_point(inputs, every[0][0].mesh, [b.mesh.bounds() for b, _ in every])
    out: list[Scene] = []
    for k, name, bases, times, _ in runs:
        per_time = [
            directions(inputs, replace(b, clip=name, clip_index=k), lights, box, s, ground)
            for (b, lights), s in zip(bases, times, strict=True)
        ]
        out += [per_time[j][d] for d in range(len(per_time[0])) for j in range(len(per_time))]
    return out


def _held(options: Any, times: list[float]) -> tuple[int, float] | None:
    """Where a clip's root is held (in_place): its clip and first time, which the later clips
    of animation.clips hold to as well, so that every clip stands on the one ground pivot."""
    if options.hold_root_at is None:
        return None
    if options.hold_clip is not None:
        return options.hold_clip  # type: ignore[no-any-return]
    index = options.animation[0] if options.animation is not None else 0
    return (index, times[0])


def _unique_clips(names: list[str | None]) -> None:
    """Two clips of animation.clips that are one (a name and an index of the same clip) would
    give one tag twice."""
    for k, name in enumerate(names):
        if name is not None and name in names[:k]:
            raise SceneError(
                ("animation", "clips", k),
                f"clip {k} is clip {names.index(name)} again ({name!r}): their tags would collide",
            )
