"""The renderer's frozen scene: what `renderer.assemble` builds from the inputs that
`schemas.boundary` makes of a document.

Registers are already filled from the presets (semantics.md section 5) and every vector is in
eye space, so the GX reference and the shaders read the same state.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from renderer.finish import Finish
from renderer.mesh import Mesh

Accuracy = Literal["hardware", "reference", "fast"]
CHANNELS = ("color0", "alpha0", "color1", "alpha1")
Vec3 = tuple[float, float, float]
RGBA = tuple[int, int, int, int]


@dataclass(frozen=True)
class Shadows:
    """A light's cast shadows (an extension beyond the patent: docs/accuracy-tiers.md,
    Extensions): a depth map of `size` x `size` texels from the light, read with a
    `pcf` x `pcf` kernel and a depth bias of `bias` texels plus the slope term."""

    size: int | None = None  # None: twice the image's larger side (renderer/gl/shadows.py)
    pcf: int = 3  # 1, 3 or 5
    bias: float = 3.0


@dataclass(frozen=True)
class Light:
    """One light's registers, in eye space (semantics.md section 5)."""

    kind: Literal["point", "spot", "directional", "specular"]
    color: RGBA
    position: Vec3  # P
    direction: Vec3  # D: the reversed direction, or the half-angle vector H for specular
    a: Vec3
    k: Vec3
    shadows: Shadows | None = None  # None: the light casts none (and costs nothing for it)


@dataclass(frozen=True)
class Channel:
    lighting: bool
    material_source: Literal["register", "vertex"]
    ambient_source: Literal["register", "vertex"]
    lights: tuple[int, ...]  # ascending
    diffuse: Literal["none", "signed", "clamp"]
    attenuation: Literal["none", "spot", "specular"]


@dataclass(frozen=True)
class Texgen:
    source: Literal["color0", "color1", "uv0", "uv1", "normal"]
    matrix: tuple[Vec3, Vec3]


@dataclass(frozen=True, eq=False)
class Texture:
    texels: NDArray[np.uint8]  # (H, W, 4): row j is t index j, column i is s index i
    filter: Literal["nearest", "linear"]
    wrap: Literal["clamp", "repeat", "mirror"]
    texel_rule: Literal["seed", "gl"]
    # t's wrap where it differs from s's (a glTF sampler's wrapT); None: t wraps as s
    wrap_t: Literal["clamp", "repeat", "mirror"] | None = None
    # a glTF material texture: sampled as glTF says, decoded from sRGB before filtering, with
    # mipmaps as its sampler's minFilter (a GL enum) says; None (ramps, PNGs, rows, mesh
    # images): fetched texel by texel under the texel rule, exactly
    min_filter: int | None = None

    @property
    def wraps(self) -> tuple[str, str]:
        """(s's wrap, t's wrap)."""
        return self.wrap, self.wrap_t or self.wrap

    @property
    def width(self) -> int:
        return int(self.texels.shape[1])

    @property
    def height(self) -> int:
        return int(self.texels.shape[0])


@dataclass(frozen=True)
class StageOp:
    a: str
    b: str
    c: str
    d: str
    bias: float
    scale: float


@dataclass(frozen=True)
class Stage:
    texgen: int | None  # None when the stage samples no texture
    texture: int | None
    raster: Literal["pair0", "pair1", "none"]
    color: StageOp
    alpha: StageOp
    konst: RGBA


@dataclass(frozen=True, eq=False)
class Camera:
    view: NDArray[np.float64]  # 4x4, world -> eye
    projection: NDArray[np.float64]  # 4x4, eye -> clip (OpenGL conventions)
    # the placement the view came from, when there is one (placed or automatic cameras):
    # answers report it, so that a client can orbit around the framing the service chose
    placed: tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]] | None = None


@dataclass(frozen=True)
class ImageSettings:
    width: int
    height: int
    background: RGBA
    cull: Literal["none", "back", "front"]
    samples: int = 1  # anti-aliasing of the final image: multisampling, resolved


@dataclass(frozen=True)
class Outputs:
    images: tuple[str, ...] = ("final",)
    vertices: bool = True
    vertex_detail: bool = False


@dataclass(frozen=True)
class Outline:
    color: RGBA
    width: float  # pixels
    method: Literal["hull", "screen", "lines"] = "hull"
    crease_angle: float | None = None  # degrees; None: the silhouette only (lines: 60)
    inner: bool = True  # lines: contours inside the figure, creases and material boundaries
    width_by_depth: bool = False  # lines: width x nearest depth / the line's depth
    material_ink: bool = False  # lines: each ink pixel the lit colour of its seed, darkened


@dataclass(frozen=True, eq=False)
class Batch:
    """A contiguous range of the mesh drawn with its own material inputs under the scene's one
    lighting and stage set-up, as the console drew each material as its own batch under one TEV
    program shape: its textures (the scene's, with material slots filled from this range's glTF
    material), its culling and its alpha mode."""

    first_triangle: int
    triangle_count: int
    first_vertex: int
    vertex_count: int
    textures: tuple[Texture, ...]
    cull: Literal["none", "back", "front"]
    alpha: Literal["opaque", "mask", "blend"] = "opaque"
    cutoff: float = 0.5


@dataclass(frozen=True, eq=False)
class Scene:
    mesh: Mesh
    camera: Camera
    image: ImageSettings
    lights: tuple[Light, ...]
    channels: tuple[Channel, Channel, Channel, Channel]  # COLOR0, ALPHA0, COLOR1, ALPHA1
    material: tuple[RGBA, RGBA]  # per pair
    ambient: tuple[RGBA, RGBA]
    texgens: tuple[Texgen, ...]
    textures: tuple[Texture, ...]
    stages: tuple[Stage, ...]  # never empty: the default stage is filled in
    accuracy: Accuracy = "hardware"
    lighting_rate: Literal["vertex", "pixel"] = "vertex"
    outputs: Outputs = field(default_factory=Outputs)
    warnings: tuple[str, ...] = ()  # what loading and resolving ignored or decided
    # per-material batches, in draw order; empty: one draw of the whole mesh with the scene's
    # own textures and culling (every scene without glTF material inputs)
    batches: tuple[Batch, ...] = ()
    alpha_cutoff: float | None = None  # alpha mode MASK: discard below it (a batch's view)
    outline: Outline | None = None
    # which frame of a sheet this is: its direction (row) and animation time (None: the
    # document's single time or none), and the box its camera framed; draws ignore it
    direction: int = 0
    time: float | None = None
    clip: str | None = None  # the animation clip's name, when the request samples one
    clip_index: int = 0  # which of animation.clips (a sheet's tags run by clip, then direction)
    # this frame's pivot as fractions of its image from the top left (the ground pivot's
    # projection), None: the sheet layout's own
    pivot: tuple[float, float] | None = None
    framed: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    sheet: SheetLayout | None = None  # how a request of several frames lays its sheet out
    finish: Finish | None = None  # pixel art and the silhouette outline, after the draw
    # pairs whose colour is the glTF material's: interpolated in linear light between vertices
    # (decoded from sRGB per vertex, encoded again per fragment), as glTF asks
    linear_pairs: tuple[int, ...] = ()


@dataclass(frozen=True)
class SheetLayout:
    """A sprite sheet's layout: `columns` a row (None: the default grid), `padding` pixels
    around and between cells, `trim` every cell to the union of the cells' content, and the
    `pivot` each cell reports, as fractions of the cell from its top left."""

    columns: int | None = None
    padding: int = 0
    trim: bool = False
    pivot: tuple[float, float] = (0.5, 0.5)
    fps: float | None = None  # a frame's time on screen, overriding the sampled times' gaps
    # the pivot on the ground under the root node, one pixel in every direction and time
    # (each frame's own `Scene.pivot`); `pivot` is then unused
    ground: bool = False
    forward: float = 0.0  # the model's front, an azimuth about +y from +z: where S is
    max_size: int = 4096  # the widest and tallest a page may be; more cells: more pages
    maps: tuple[str, ...] = ()  # sheets of the same cells beside the final: normal, depth


def batch_scene(scene: Scene, batch: Batch) -> Scene:
    """The scene as one batch draws it: its textures, culling and alpha test."""
    return replace(
        scene,
        textures=batch.textures,
        image=replace(scene.image, cull=batch.cull),
        batches=(),
        alpha_cutoff=batch.cutoff if batch.alpha == "mask" else None,
    )


def sampled_texgens(scene: Scene) -> dict[int, int]:
    """texgen -> the texture the first stage sampling it uses."""
    out: dict[int, int] = {}
    for stage in scene.stages:
        if stage.texgen is not None and stage.texture is not None:
            out.setdefault(stage.texgen, stage.texture)
    return out


def draw_order(scene: Scene) -> list[Batch]:
    """Opaque and MASK batches in glTF order, then BLEND batches back to front by the eye depth
    of their vertices' centroid (glTF 2.0 section 3.9.4 leaves the order to the renderer; back
    to front is what blending needs)."""
    solid = [b for b in scene.batches if b.alpha != "blend"]
    blend = [b for b in scene.batches if b.alpha == "blend"]
    if blend:
        pos = scene.mesh.positions
        view = scene.camera.view

        def depth(b: Batch) -> float:
            c = pos[b.first_vertex : b.first_vertex + b.vertex_count].mean(axis=0)
            return float(view[2, :3] @ c + view[2, 3])

        blend.sort(key=depth)  # the farthest (most negative z) first; stable for ties
    return solid + blend
