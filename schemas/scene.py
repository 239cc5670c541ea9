"""The scene document of `spec/api.md` as pydantic models.

Defaults and bounds follow the spec (semantics.md section 9 for the bounds). Unknown fields are
refused everywhere, so a typo never passes silently. Cross-field rules are model validators that
raise with the location of the offending field. The shared bounds, value types and base model
are in schemas/base.py; frames over time and sprite finishes (animation, turntable, sheet,
pixel art, outline) in schemas/frames.py.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import InitErrorDetails, PydanticCustomError, ValidationError

from schemas.base import (
    ALPHA_ONLY_INVALID,
    CHANNEL_NAMES,
    MAX_BUILTIN_DETAIL,
    MAX_CAMERA_COORD,
    MAX_COEFFICIENT,
    MAX_FRAMES,
    MAX_IMAGE_SIZE,
    MAX_LIGHT_POSITION,
    MAX_LIGHTS,
    MAX_MESH_COORD,
    MAX_MORPH_TARGETS,
    MAX_MORPH_WEIGHT,
    MAX_STAGES,
    MAX_TEXGENS,
    MAX_TEXTURE_SIZE,
    MAX_TEXTURES,
    RGBA8,
    Coefficients,
    ImageName,
    LightIndex,
    Model,
    ShadowOptions,
    StageInput,
    Vec2,
    Vec3,
    _error,
    _norm,
)
from schemas.frames import Animation, ModelFacing, Outline, PixelArt, Sheet, Turntable
from schemas.looks import Look, expand_document
from schemas.ramps import Ramp, ramp_rows

# ----------------------------------------------------------------------------------------- mesh


class MeshArrays(Model):
    positions: Annotated[list[Vec3], Field(min_length=3)]
    normals: list[Vec3] | None = None
    colors: list[RGBA8] | None = None
    uvs: list[Vec2] | None = None
    indices: Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=3)] | None = None

    @model_validator(mode="after")
    def _consistent(self) -> MeshArrays:
        n = len(self.positions)
        errors: list[InitErrorDetails] = []
        for name in ("normals", "colors", "uvs"):
            arr = getattr(self, name)
            if arr is not None and len(arr) != n:
                errors.append(
                    _error((name,), f"has {len(arr)} entries but positions has {n}", len(arr))
                )
        if self.indices is None:
            if n % 3:
                errors.append(
                    _error(
                        ("positions",),
                        f"without indices the count must be a multiple of 3, got {n}",
                    )
                )
        else:
            if len(self.indices) % 3:
                errors.append(
                    _error(
                        ("indices",),
                        f"count must be a multiple of 3 (triangles), got {len(self.indices)}",
                    )
                )
            for k, i in enumerate(self.indices):
                if i >= n:
                    errors.append(
                        _error(("indices", k), f"index {i} is out of range for {n} positions", i)
                    )
                    break
        for k, p in enumerate(self.positions):
            if max(abs(x) for x in p) > MAX_MESH_COORD:
                errors.append(
                    _error(("positions", k), f"coordinate beyond the bound {MAX_MESH_COORD:g}", p)
                )
                break
        if errors:
            raise ValidationError.from_exception_data("MeshArrays", errors)
        return self


class Mesh(Model):
    """Exactly one of glb, gltf, arrays, builtin, model (or file, on the command line only)."""

    # "exactly one of", as the schema says it (the file form is the command line's only)
    model_config = ConfigDict(
        json_schema_extra={
            "oneOf": [{"required": [k]} for k in ("glb", "gltf", "arrays", "builtin", "model")]
        }
    )

    glb: str | None = Field(default=None, description="base64 of a .glb file")
    gltf: dict[str, Any] | None = Field(
        default=None, description="glTF 2.0 JSON; buffers and images as data: URIs only"
    )
    arrays: MeshArrays | None = None
    builtin: Literal["sphere", "torus", "knot", "cube"] | None = None
    model: Annotated[str, Field(pattern=r"^sha256:[0-9a-f]{64}$")] | None = Field(
        default=None,
        description="a .glb stored with POST /v1/models, by the id it answered; a 404 once the "
        "store has let it go",
    )
    detail: Annotated[int, Field(ge=0, le=MAX_BUILTIN_DETAIL)] = 3
    scene: Annotated[int, Field(ge=0, le=MAX_MORPH_TARGETS)] | None = Field(
        default=None,
        description="glTF meshes: which of the file's scenes is drawn (default: the file's "
        "`scene`, else scene 0)",
    )
    file: str | None = Field(
        default=None, description="command line only: a .glb/.gltf path next to the scene file"
    )
    morph_weights: (
        dict[
            Annotated[str, Field(pattern=r"^(0|[1-9][0-9]{0,5})$")],
            Annotated[
                list[
                    Annotated[
                        float, Field(ge=-MAX_MORPH_WEIGHT, le=MAX_MORPH_WEIGHT, allow_inf_nan=False)
                    ]
                ],
                Field(max_length=MAX_MORPH_TARGETS),
            ],
        ]
        | None
    ) = Field(
        default=None,
        description="glTF meshes: morph weights by mesh index (a string key), overriding the "
        "file's default weights of that mesh",
    )

    @model_validator(mode="after")
    def _one_source(self, info: ValidationInfo) -> Mesh:
        given = [
            k
            for k in ("glb", "gltf", "arrays", "builtin", "model", "file")
            if getattr(self, k) is not None
        ]
        if len(given) != 1:
            raise PydanticCustomError(
                "value_error",
                "give exactly one of glb, gltf, arrays, builtin, model; got {given}",
                {"given": ", ".join(given) or "none"},
            )
        for name in ("morph_weights", "scene"):
            value = getattr(self, name)
            if value is not None and (self.builtin is not None or self.arrays is not None):
                raise ValidationError.from_exception_data(
                    "Mesh", [_error((name,), "only applies to a glTF mesh", value)]
                )
        if "detail" in self.model_fields_set and self.builtin is None:
            raise ValidationError.from_exception_data(
                "Mesh", [_error(("detail",), "only applies to a builtin mesh", self.detail)]
            )
        if self.file is not None and not (info.context or {}).get("allow_file", False):
            raise ValidationError.from_exception_data(
                "Mesh",
                [
                    _error(
                        ("file",),
                        "mesh.file is accepted by the command line only; send the model "
                        "embedded (glb or gltf with data: URIs)",
                        self.file,
                    )
                ],
            )
        return self


# --------------------------------------------------------------------------------------- camera


ViewName = Literal["front", "back", "left", "right", "top", "bottom", "three_quarter"]
# (azimuth, elevation) in degrees of each named view: azimuth turns about +y from +z towards +x
VIEWS: dict[str, tuple[float, float]] = {
    "front": (0.0, 0.0),
    "back": (180.0, 0.0),
    "right": (90.0, 0.0),
    "left": (-90.0, 0.0),
    "top": (0.0, 90.0),
    "bottom": (0.0, -90.0),
    "three_quarter": (45.0, 30.0),
}
PLACEMENT_FIELDS = ("eye", "target", "up")
DIRECTION_FIELDS = ("view", "azimuth", "elevation")


class Camera(Model):
    """A placed camera (eye, target, up), the model's own (`gltf`), or the automatic camera:
    without eye, target, up and gltf the view frames the mesh, from `view` / `azimuth` /
    `elevation` when given, with the lens fields (projection, fov_y, ortho_height, near, far)
    as given."""

    eye: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 3.0])
    target: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    up: Vec3 = Field(default_factory=lambda: [0.0, 1.0, 0.0])
    projection: Literal["perspective", "orthographic"] = "perspective"
    # from 1e-4 degrees: below, tan(fov_y / 2) underflows towards 0 and the projection has no
    # finite matrix
    fov_y: Annotated[float, Field(ge=1e-4, lt=180.0, allow_inf_nan=False)] = 45.0
    ortho_height: Annotated[float, Field(gt=0.0, le=MAX_CAMERA_COORD, allow_inf_nan=False)] = 2.0
    pixels_per_unit: Annotated[float, Field(gt=0.0, le=1e6, allow_inf_nan=False)] | None = Field(
        default=None,
        description="orthographic: pixels a world unit spans (ortho_height is then the image's "
        "height over it), so that characters of one game share one scale across requests and "
        "models",
    )
    near: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] = 0.1
    far: Annotated[float, Field(gt=0.0, le=MAX_CAMERA_COORD * 10, allow_inf_nan=False)] = 100.0
    gltf: Annotated[int, Field(ge=0)] | None = Field(
        default=None, description="the glTF model's camera of this index, at its node"
    )
    view: ViewName | None = Field(
        default=None, description="automatic camera: the side it looks from"
    )
    azimuth: Annotated[float, Field(ge=-360.0, le=360.0, allow_inf_nan=False)] | None = Field(
        default=None, description="automatic camera: degrees about +y from +z towards +x"
    )
    elevation: Annotated[float, Field(ge=-90.0, le=90.0, allow_inf_nan=False)] | None = Field(
        default=None, description="automatic camera: degrees above the horizon"
    )

    @property
    def framed(self) -> bool:
        """Automatic framing: no placement field and no glTF camera given."""
        given = self.model_fields_set
        return self.gltf is None and not any(f in given for f in PLACEMENT_FIELDS)

    def direction(self) -> tuple[float, float]:
        """The automatic camera's (azimuth, elevation) in degrees."""
        az, el = VIEWS[self.view or "front"]
        return (
            self.azimuth if self.azimuth is not None else az,
            self.elevation if self.elevation is not None else el,
        )

    @model_validator(mode="after")
    def _geometry(self) -> Camera:
        errors: list[InitErrorDetails] = []
        given = self.model_fields_set
        placed = [f for f in PLACEMENT_FIELDS if f in given]
        if self.gltf is not None:
            others = [f for f in given if f != "gltf"]
            if others:
                errors.append(
                    _error(
                        ("gltf",),
                        f"the model's camera brings its own placement and lens; leave out {', '.join(sorted(others))}",
                        self.gltf,
                    )
                )
        elif placed:
            direction = [f for f in DIRECTION_FIELDS if f in given]
            if direction:
                errors.append(
                    _error(
                        (direction[0],),
                        f"applies to the automatic camera only; this camera gives {', '.join(placed)}",
                    )
                )
        if self.pixels_per_unit is not None:
            if self.projection != "orthographic":
                errors.append(
                    _error(("pixels_per_unit",), "applies to projection orthographic only")
                )
            if "ortho_height" in given:
                errors.append(
                    _error(("pixels_per_unit",), "give ortho_height or pixels_per_unit, not both")
                )
        for name in ("eye", "target"):
            v = getattr(self, name)
            if max(abs(x) for x in v) > MAX_CAMERA_COORD:
                errors.append(
                    _error((name,), f"coordinate beyond the bound {MAX_CAMERA_COORD:g}", v)
                )
        view = [t - e for t, e in zip(self.target, self.eye, strict=True)]
        dist = _norm(view)
        if dist < 1e-9:
            errors.append(_error(("eye",), "eye equals target: no view direction", self.eye))
        elif _norm(self.up) < 1e-12:
            errors.append(_error(("up",), "up must be non-zero", self.up))
        else:
            u = self.up
            cross = [
                view[1] * u[2] - view[2] * u[1],
                view[2] * u[0] - view[0] * u[2],
                view[0] * u[1] - view[1] * u[0],
            ]
            if _norm(cross) <= 1e-9 * dist * _norm(u):
                errors.append(_error(("up",), "up is parallel to the view direction", self.up))
        if self.near >= self.far:
            errors.append(
                _error(("near",), f"near ({self.near}) must be less than far ({self.far})")
            )
        if errors:
            raise ValidationError.from_exception_data("Camera", errors)
        return self


class Image(Model):
    width: Annotated[int, Field(ge=1, le=MAX_IMAGE_SIZE)] = 512
    height: Annotated[int, Field(ge=1, le=MAX_IMAGE_SIZE)] = 512
    background: RGBA8 = Field(default_factory=lambda: [0, 0, 0, 0])
    samples: Literal[1, 2, 4, 8] = Field(
        default=1,
        description="anti-aliasing of the final image by multisampling: shading stays one "
        "exact value a pixel, only coverage at edges blends; debug images and the dump are "
        "unchanged. Up to what the driver offers (llvmpipe: 4)",
    )
    cull: Literal["none", "back", "front", "material"] = Field(
        default="none",
        description="material: each glTF primitive as its material says (doubleSided: none, "
        "else back)",
    )


# --------------------------------------------------------------------------------------- lights

SpotFn = Literal["off", "flat", "cos", "cos2", "sharp", "ring1", "ring2"]
DistanceFn = Literal["off", "gentle", "medium", "steep"]


class Spot(Model):
    cutoff: Annotated[float, Field(gt=0.0, le=90.0, allow_inf_nan=False)] = 30.0
    fn: SpotFn = "off"


class Distance(Model):
    ref_distance: Annotated[float, Field(gt=0.0, le=MAX_LIGHT_POSITION, allow_inf_nan=False)] = 1.0
    ref_brightness: Annotated[float, Field(gt=0.0, lt=1.0, allow_inf_nan=False)] = 0.5
    fn: DistanceFn = "off"


class Light(Model):
    kind: Literal["point", "spot", "directional", "specular"] = "point"
    space: Literal["world", "view"] = "world"
    color: RGBA8 = Field(default_factory=lambda: [255, 255, 255, 255])
    position: Vec3 | None = None
    direction: Vec3 | None = None
    spot: Spot = Field(default_factory=Spot)
    distance: Distance = Field(default_factory=Distance)
    shininess: Annotated[float, Field(ge=0.0, le=2 * MAX_COEFFICIENT, allow_inf_nan=False)] = 16.0
    a: Coefficients | None = None
    k: Coefficients | None = None
    shadows: bool | ShadowOptions = Field(
        default=False,
        description="cast shadows from this light: true, or {size, pcf, bias}; computed per "
        "pixel (a scene with a shadowed light lights per pixel unless lighting_rate says "
        "vertex, which is refused)",
    )

    def shadow_options(self) -> ShadowOptions | None:
        if self.shadows is False:
            return None
        return self.shadows if isinstance(self.shadows, ShadowOptions) else ShadowOptions()

    @model_validator(mode="after")
    def _needs(self) -> Light:
        errors: list[InitErrorDetails] = []
        if self.kind in ("point", "spot") and self.position is None:
            errors.append(_error(("position",), f"a {self.kind} light needs a position"))
        if self.kind in ("spot", "directional", "specular") and self.direction is None:
            errors.append(_error(("direction",), f"a {self.kind} light needs a direction"))
        if self.position is not None and _norm(self.position) > MAX_LIGHT_POSITION:
            errors.append(
                _error(
                    ("position",),
                    f"|position| is beyond the bound {MAX_LIGHT_POSITION:g}",
                    self.position,
                )
            )
        if self.direction is not None and _norm(self.direction) < 1e-12:
            errors.append(_error(("direction",), "direction must be non-zero", self.direction))
        if errors:
            raise ValidationError.from_exception_data("Light", errors)
        return self


def _default_light() -> list[Light]:
    return [Light(kind="directional", direction=[-1.0, -1.0, -1.0])]


# ------------------------------------------------------------------------------------- channels


class Channel(Model):
    lighting: bool = False
    material_source: Literal["register", "vertex", "gltf"] = Field(
        default="register",
        description="gltf: each primitive's glTF baseColorFactor (x COLOR_0), formed in linear "
        "light and sRGB-encoded to 8 bits per vertex, then interpolated in linear light and "
        "encoded again per fragment, as glTF says (at the vertex rate the lit pair, at the "
        "pixel rate the material colour each fragment is lit with); replaces the pair's vertex "
        "colour",
    )
    ambient_source: Literal["register", "vertex"] = "register"
    lights: Annotated[list[LightIndex], Field(max_length=MAX_LIGHTS)] | None = Field(
        default=None, description="light indices; default every light given"
    )
    diffuse: Literal["clamp", "signed", "none"] = "clamp"
    attenuation: Literal["spot", "specular", "none"] = "spot"

    @field_validator("lights")
    @classmethod
    def _unique(cls, v: list[int] | None) -> list[int] | None:
        if v is not None and len(set(v)) != len(v):
            raise ValueError(f"light indices must be unique, got {v}")
        return v


class LitChannel(Channel):
    lighting: bool = True


class Channels(Model):
    color0: LitChannel = Field(default_factory=LitChannel)
    alpha0: Channel = Field(default_factory=Channel)
    color1: Channel = Field(default_factory=Channel)
    alpha1: Channel = Field(default_factory=Channel)


class Registers(Model):
    material0: RGBA8 = Field(default_factory=lambda: [255, 255, 255, 255])
    ambient0: RGBA8 = Field(default_factory=lambda: [0, 0, 0, 255])
    material1: RGBA8 = Field(default_factory=lambda: [255, 255, 255, 255])
    ambient1: RGBA8 = Field(default_factory=lambda: [0, 0, 0, 255])


# ------------------------------------------------------------------------------ texgens, textures


class Texgen(Model):
    source: Literal["color0", "color1", "uv0", "uv1", "normal"] = Field(
        default="color0",
        description="color0 / color1: s = R/255, t = G/255 of the lit pair; uv0 / uv1: the "
        "texture coordinates through the matrix; normal: the eye-space unit normal (x right, y "
        "up, z towards the viewer) through the matrix, the console's normal texgen (a rim: "
        "[[0, 0, 1], [0, 0, 0]] gives s = how much the surface faces the viewer)",
    )
    matrix: Annotated[list[Vec3], Field(min_length=2, max_length=2)] = Field(
        default_factory=lambda: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        description="2x3: applied to (u, v, 1) for uv sources, to (x, y, z) for the normal; "
        "colour sources take none",
    )


class Texture(Model):
    model_config = ConfigDict(
        json_schema_extra={
            "oneOf": [{"required": [k]} for k in ("rows", "png", "mesh_image", "material", "ramp")]
        }
    )
    rows: (
        Annotated[
            list[Annotated[list[RGBA8], Field(min_length=1, max_length=MAX_TEXTURE_SIZE)]],
            Field(min_length=1, max_length=MAX_TEXTURE_SIZE),
        ]
        | None
    ) = None
    png: str | None = Field(default=None, description="base64 PNG, RGBA8, no colour conversion")
    mesh_image: Annotated[int, Field(ge=0)] | None = Field(
        default=None, description="an image embedded in the glTF mesh, by index"
    )
    material: Literal["baseColor", "emissive"] | None = Field(
        default=None,
        description="each glTF primitive's own texture in this material slot, with its "
        "texCoord, sampler (filter, wrap, minFilter's mipmaps) and KHR_texture_transform; white "
        "where a primitive has none. Sampled as glTF says: decoded from sRGB before it is "
        "filtered and mipmapped (LINEAR_MIPMAP_LINEAR where the file is silent), the stage "
        "seeing the sRGB encoding of the result in 8 bits. filter and wrap here apply where the "
        "glTF sampler does not say",
    )
    ramp: Ramp | None = Field(
        default=None,
        description="a ramp by stops: becomes `rows` (one row of `size` texels) that switch "
        "where the stops say under this texture's texel_rule and filter; scene.json shows the rows",
    )
    filter: Literal["nearest", "linear"] = "nearest"
    wrap: Literal["clamp", "repeat", "mirror"] = "clamp"
    texel_rule: Literal["seed", "gl"] = "seed"

    @model_validator(mode="after")
    def _one_source(self) -> Texture:
        given = [
            k
            for k in ("rows", "png", "mesh_image", "material", "ramp")
            if getattr(self, k) is not None
        ]
        if len(given) != 1:
            raise PydanticCustomError(
                "value_error",
                "give exactly one of rows, png, mesh_image, material, ramp; got {given}",
                {"given": ", ".join(given) or "none"},
            )
        if self.ramp is not None:
            # the rows replace the ramp (a new instance: the model is frozen), so that
            # scene.json shows what is sampled
            values = {k: getattr(self, k) for k in type(self).model_fields}
            values.update(rows=ramp_rows(self.ramp, self.texel_rule, self.filter), ramp=None)
            made = (self.model_fields_set - {"ramp"}) | {"rows"}
            return type(self).model_construct(_fields_set=made, **values)
        if self.rows is not None:
            width = len(self.rows[0])
            for j, row in enumerate(self.rows):
                if len(row) != width:
                    raise ValidationError.from_exception_data(
                        "Texture",
                        [
                            _error(
                                ("rows", j),
                                f"ragged rows: row {j} has {_texels(len(row))}, row 0 has {width}",
                            )
                        ],
                    )
        return self


# ----------------------------------------------------------------------------------------- stages


class StageOp(Model):
    """One op of a stage; a field left out takes the preset's value."""

    a: StageInput | None = None
    b: StageInput | None = None
    c: StageInput | None = None
    d: StageInput | None = None
    bias: float | None = None
    scale: float | None = None

    @field_validator("bias")
    @classmethod
    def _bias(cls, v: float | None) -> float | None:
        if v is None:
            return v
        if v not in (0.0, 0.5, -0.5):
            raise ValueError(f"bias must be 0, 0.5 or -0.5, got {v}")
        return float(v)

    @field_validator("scale")
    @classmethod
    def _scale(cls, v: float | None) -> float | None:
        if v is None:
            return v
        if v not in (0.5, 1.0, 2.0, 4.0):
            raise ValueError(f"scale must be 0.5, 1, 2 or 4, got {v}")
        return float(v)


class Stage(Model):
    texgen: Annotated[int, Field(ge=0, le=MAX_TEXGENS - 1)] = 0
    texture: Annotated[int, Field(ge=0, le=MAX_TEXTURES - 1)] = 0
    raster: Literal["pair0", "pair1", "none"] = "pair0"
    preset: Literal["modulate", "replace", "passclr", "decal", "blend"] = "modulate"
    color: StageOp | None = None
    alpha: StageOp | None = None
    konst: RGBA8 = Field(default_factory=lambda: [255, 255, 255, 255])

    @model_validator(mode="after")
    def _alpha_inputs(self) -> Stage:
        if self.alpha is not None:
            for name in ("a", "b", "c", "d"):
                v = getattr(self.alpha, name)
                if v in ALPHA_ONLY_INVALID:
                    raise ValidationError.from_exception_data(
                        "Stage",
                        [
                            _error(
                                ("alpha", name),
                                f"'{v}' is a colour-op input; the alpha op takes "
                                "prev, texture, raster, konst, one, half, zero",
                                v,
                            )
                        ],
                    )
        return self


class Outputs(Model):
    images: Annotated[list[ImageName], Field(max_length=7)] = Field(
        default_factory=lambda: list[ImageName](["final"])
    )
    vertices: bool = True
    vertex_detail: bool = False

    @field_validator("images")
    @classmethod
    def _unique(cls, v: list[str]) -> list[str]:
        if len(set(v)) != len(v):
            raise ValueError(f"image names must be unique, got {v}")
        return v


# ------------------------------------------------------------------------------------------ scene


class Scene(Model):
    mesh: Mesh = Field(
        description="the model: a builtin, arrays, a .glb or glTF JSON, a stored model"
    )
    camera: Camera | None = Field(default=None, description="absent: the view frames the mesh")
    image: Image = Field(
        default_factory=Image, description="size, background, culling, anti-aliasing samples"
    )
    lights: Annotated[list[Light], Field(max_length=MAX_LIGHTS)] = Field(
        default_factory=_default_light,
        description="up to 8 lights; default one white directional light along (-1, -1, -1), "
        "in the world (a sheet's, of several frames: in each view, so that every direction is "
        "lit alike)",
    )
    channels: Channels = Field(
        default_factory=Channels,
        description="COLOR0, ALPHA0, COLOR1, ALPHA1: which lights each sums and how",
    )
    registers: Registers = Field(
        default_factory=Registers, description="the material and ambient colours of each pair"
    )
    texgens: Annotated[list[Texgen], Field(max_length=MAX_TEXGENS)] = Field(
        default_factory=list,
        description="texture coordinates: from a lit colour (s = R/255) or from uv0 / uv1",
    )
    textures: Annotated[list[Texture], Field(max_length=MAX_TEXTURES)] = Field(
        default_factory=list, description="ramps and images the stages sample"
    )
    stages: Annotated[list[Stage], Field(max_length=MAX_STAGES)] = Field(
        default_factory=list,
        description="combine stages (the TEV form); default: modulate of texture 0 and pair "
        "0 when a texture exists, else pair 0's colour",
    )
    accuracy: Literal["hardware", "reference", "fast"] = Field(
        default="hardware",
        description="hardware: the console's 8-bit arithmetic on the GPU; reference: the CPU "
        "in float64; fast: float lighting, the GPU's sampler",
    )
    lighting_rate: Literal["vertex", "pixel"] = Field(
        default="vertex", description="lighting per vertex (the console's) or per fragment"
    )
    outputs: Outputs = Field(
        default_factory=Outputs, description="which images, and the per-vertex dump"
    )
    animation: Animation | None = Field(
        default=None, description="glTF meshes: pose the model at one sample of an animation"
    )
    outline: Outline | None = Field(default=None, description="an ink line around the silhouette")
    views: Annotated[list[Camera], Field(min_length=1, max_length=MAX_FRAMES)] | None = Field(
        default=None, description="several frames in one request, one camera each"
    )
    turntable: Turntable | None = Field(
        default=None,
        description="frames around the model; `camera` may give the lens (fov_y, projection)",
    )
    sheet: Sheet | None = Field(default=None, description="the sprite sheet's layout")
    model: ModelFacing | None = Field(
        default=None, description="which way the model faces (model.forward; glTF: +z)"
    )
    pixel_art: PixelArt | None = Field(
        default=None, description="a sprite's finish: majority downscale, binary alpha, palette"
    )
    look: Look | None = Field(
        default=None,
        exclude=True,  # dumps show the expansion (scene.json), which is the scene itself
        description="artist-level sugar (schemas/looks.py), expanded into channels, registers, "
        "texgens, textures and stages (and lights, with look.light) before validation; giving "
        "one of those too is refused",
    )
    gltf_lights: bool = Field(
        default=False,
        description="glTF meshes: the file's KHR_lights_punctual lights, placed by their nodes, "
        "as GX lights (the first 8; renderer/gltf/lights.py says how each is fitted); "
        "`lights` beside it is refused",
    )
    framing: Literal["shared", "each"] | None = Field(
        default=None,
        description="shared: one camera fit to the union of the model's bounds over every frame "
        "(all times, all directions), so that scale and ground line hold across a sheet; each: "
        "a fit per view. Default: shared with several animation times, else each",
    )

    def directions(self) -> int:
        """The request's directions: its views, its turntable's frames, or 1."""
        if self.views is not None:
            return len(self.views)
        return self.turntable.frames if self.turntable is not None else 1

    def frame_count(self) -> int:
        """Directions x animation times."""
        times = self.animation.sampled() if self.animation is not None else 1
        return self.directions() * times

    def several(self) -> bool:
        """Whether the answer holds several frames (a sheet): views, a turntable or times."""
        times = self.animation is not None and self.animation.sampling()
        return self.views is not None or self.turntable is not None or times

    def downscale(self) -> int:
        """How many times larger than the image it is drawn (pixel_art.downscale, else 1)."""
        return self.pixel_art.downscale if self.pixel_art is not None else 1

    @model_validator(mode="before")
    @classmethod
    def _expand_look(cls, data: Any) -> Any:
        """A look becomes ordinary fields before anything else is validated."""
        if not isinstance(data, dict) or data.get("look") is None:
            return data
        try:
            look = Look.model_validate(data["look"])
        except ValidationError as e:
            raise ValidationError.from_exception_data(
                "Scene", [_error(("look", *x["loc"]), x["msg"]) for x in e.errors()]
            ) from None
        expanded, conflicts = expand_document(data, look)
        if conflicts:
            raise ValidationError.from_exception_data(
                "Scene", [_error(loc, msg) for loc, msg in conflicts]
            )
        return expanded

    def as_given(self) -> dict[str, Any]:
        """The document as it was given, with a look expanded and ramps made rows: the fields
        set, no defaults filled in, so it validates again as an ordinary scene."""
        return self.model_dump(mode="json", exclude_unset=True, exclude_none=True)

    def filled(self) -> dict[str, Any]:
        """The document with its defaults filled in (a zip answer's scene.json), less the
        defaults that do not apply to it and that a scene may not carry beside what it gives
        (mesh.detail for a file, camera.view beside an eye): so it validates again, to the
        same scene. Found by validating: a refused field that the document did not give is a
        default, and is left out."""
        given = self.as_given()
        out = self.model_dump(mode="json", exclude_none=True)
        for _ in range(16):  # each turn leaves out at least one field
            try:
                Scene.model_validate(out, context={"allow_file": True})
            except ValidationError as e:
                dropped = False
                for err in e.errors():
                    loc = tuple(err["loc"])
                    if loc and not _holds(given, loc) and _drop(out, loc):
                        dropped = True
                if not dropped:
                    return given
            else:
                return out
        return given

    def shared_framing(self) -> bool:
        if self.framing is not None:
            return self.framing == "shared"
        return self.animation is not None and self.animation.sampled() > 1

    @model_validator(mode="after")
    def _references(self) -> Scene:
        errors: list[InitErrorDetails] = []
        if self.views is not None and self.turntable is not None:
            errors.append(_error(("turntable",), "give views or turntable, not both"))
        if self.views is not None and self.camera is not None:
            errors.append(_error(("camera",), "with views, each view is a camera: leave it out"))
        if self.animation is not None and (
            self.mesh.builtin is not None or self.mesh.arrays is not None
        ):
            errors.append(_error(("animation",), "only applies to a glTF mesh"))
        if self.frame_count() > MAX_FRAMES:
            which = self.animation.sampling_field() if self.animation else "frames"
            errors.append(
                _error(
                    ("animation", which),
                    f"{self.directions()} direction(s) x {self.animation.sampled() if self.animation else 1} "
                    f"time(s) make {self.frame_count()} frames; a request renders at most {MAX_FRAMES}",
                )
            )
        if self.sheet is not None:
            pad = self.sheet.padding
            w, h = self.image.width, self.image.height
            if max(w, h) + 2 * pad > self.sheet.max_size:
                errors.append(
                    _error(
                        ("sheet", "max_size"),
                        f"a {w}x{h} cell with padding {pad} needs {max(w, h) + 2 * pad} px, past "
                        f"max_size {self.sheet.max_size}",
                    )
                )
        if self.gltf_lights:
            if "lights" in self.model_fields_set:
                for loc in (("gltf_lights",), ("lights",)):
                    errors.append(
                        _error(loc, "give lights or gltf_lights (the file's lights), not both")
                    )
            if self.mesh.builtin is not None or self.mesh.arrays is not None:
                errors.append(_error(("gltf_lights",), "only applies to a glTF mesh"))
        # the file's lights are counted once it is read (renderer.assemble)
        n_lights = MAX_LIGHTS if self.gltf_lights else len(self.lights)
        for name in CHANNEL_NAMES:
            ch: Channel = getattr(self.channels, name)
            for k, i in enumerate(ch.lights or []):
                if i >= n_lights:
                    errors.append(
                        _error(
                            ("channels", name, "lights", k),
                            f"light {i} is not in lights (which has {n_lights})",
                            i,
                        )
                    )
        for s, stage in enumerate(self.stages):
            uses_texture = stage_uses_texture(stage)
            explicit = stage.model_fields_set
            for field, index, given in (
                ("texgen", stage.texgen, len(self.texgens)),
                ("texture", stage.texture, len(self.textures)),
            ):
                if not (uses_texture or field in explicit) or index < given:
                    continue
                msg = f"{field} {index} is not in {field}s (which has {given})"
                if field not in explicit:
                    # the user never wrote the index: say where the need comes from
                    msg += (
                        f"; {field} {index} is the default, needed because the stage reads "
                        f"its texture ({_texture_reader(stage)})"
                    )
                errors.append(_error(("stages", s, field), msg, index))
        if not self.stages and self.textures and not self.texgens:
            errors.append(
                _error(
                    ("texgens",),
                    "a texture is given and no stages: the default stage samples texture 0 with "
                    "texgen 0, so give at least one texgen",
                )
            )
        if self.mesh.arrays is not None or self.mesh.builtin is not None:
            for t, tex in enumerate(self.textures):
                if tex.mesh_image is not None:
                    errors.append(
                        _error(("textures", t, "mesh_image"), "the mesh is not a glTF model")
                    )
        shadowed = [i for i, light in enumerate(self.lights) if light.shadows is not False]
        if shadowed and self.lighting_rate == "vertex" and "lighting_rate" in self.model_fields_set:
            for i in shadowed:
                errors.append(
                    _error(
                        ("lights", i, "shadows"),
                        "shadows are computed per pixel, and lighting_rate is vertex: set it "
                        "to pixel, or leave it out",
                    )
                )
        if errors:
            raise ValidationError.from_exception_data("Scene", errors)
        if shadowed and self.lighting_rate == "vertex":
            # a shadow is a per-pixel term (docs/accuracy-tiers.md, Extensions)
            object.__setattr__(self, "lighting_rate", "pixel")
        if (
            self.outline is not None
            and "method" not in self.outline.model_fields_set
            and (self.look is not None or self.several())
        ):
            # a look's and a sheet's outline is the lines method unless asked otherwise: closed
            # on any model and background, exactly `width` wide; the hull opens on split
            # vertices and inks a blob where one part passes in front of another, the
            # silhouette draws no inner line (docs/finish.md, Outlines)
            lines = self.outline.model_copy(update={"method": "lines"})
            object.__setattr__(self, "outline", lines)
        line = self.outline
        if line is not None and line.method != "lines":
            # the options only the lines method has, each refused by name for the others
            refused = [
                _error(("outline", field), f"{what}, not {line.method}'s")
                for field, given, what in (
                    ("color", line.color == "material", "material ink is the lines method's"),
                    ("width_by_depth", line.width_by_depth, "thinning with depth is lines'"),
                )
                if given
            ]
            if refused:
                raise ValidationError.from_exception_data("Scene", refused)
        if self.several() and "lights" not in self.model_fields_set and not self.gltf_lights:
            # a sheet's default light turns with its camera: every direction lit alike (a
            # world light left the back rows of a turntable in the shadow band)
            lights = [light.model_copy(update={"space": "view"}) for light in self.lights]
            object.__setattr__(self, "lights", lights)
        if self.several() and "vertices" not in self.outputs.model_fields_set:
            # a sheet's answer carries the per-vertex dump only when asked: 9.4 MB of an
            # 8-frame 128 px zip was dump, 40 KB the rest (api.md, sprite sheets)
            outputs = self.outputs.model_copy(update={"vertices": False})
            object.__setattr__(self, "outputs", outputs)  # frozen: set once, while validating
        return self


PRESET_OPS: dict[str, tuple[dict[str, str], dict[str, str]]] = {
    # (colour op, alpha op) as (a, b, c, d) of out = d + (1-c)*a + c*b  (semantics.md section 8)
    "modulate": (
        {"a": "zero", "b": "texture", "c": "raster", "d": "zero"},
        {"a": "zero", "b": "texture", "c": "raster", "d": "zero"},
    ),
    "replace": (
        {"a": "zero", "b": "zero", "c": "zero", "d": "texture"},
        {"a": "zero", "b": "zero", "c": "zero", "d": "texture"},
    ),
    "passclr": (
        {"a": "zero", "b": "zero", "c": "zero", "d": "raster"},
        {"a": "zero", "b": "zero", "c": "zero", "d": "raster"},
    ),
    # GX_DECAL: lerp(raster, texture, texture alpha); alpha from the raster.
    "decal": (
        {"a": "raster", "b": "texture", "c": "texture_alpha", "d": "zero"},
        {"a": "zero", "b": "zero", "c": "zero", "d": "raster"},
    ),
    # GX_BLEND: raster*(1 - texture) + texture; alpha modulated.
    "blend": (
        {"a": "raster", "b": "one", "c": "texture", "d": "zero"},
        {"a": "zero", "b": "texture", "c": "raster", "d": "zero"},
    ),
}


def _merge(preset: dict[str, str], op: StageOp | None) -> dict[str, Any]:
    out: dict[str, Any] = {**preset, "bias": 0.0, "scale": 1.0}
    if op is not None:
        out.update({k: v for k, v in op.model_dump().items() if v is not None})
    return out


def stage_ops(stage: Stage) -> tuple[dict[str, Any], dict[str, Any]]:
    """The stage's colour and alpha ops as dicts (a, b, c, d, bias, scale): the preset's, with
    every field given in the stage's explicit `color` / `alpha` taking its place."""
    colour, alpha = PRESET_OPS[stage.preset]
    return _merge(colour, stage.color), _merge(alpha, stage.alpha)


def _texture_reader(stage: Stage) -> str:
    """Which part of a stage reads its texture, for an error message."""
    colour, alpha = stage_ops(stage)
    for kind, op, given in (("colour", colour, stage.color), ("alpha", alpha, stage.alpha)):
        for n in ("a", "b", "c", "d"):
            if op[n] in ("texture", "texture_alpha"):
                if given is not None and getattr(given, n) is not None:
                    return f"{'color' if kind == 'colour' else 'alpha'}.{n} is '{op[n]}'"
                return f"preset '{stage.preset}' reads it in its {kind} op"
    return "?"


def _texels(n: int) -> str:
    return f"{n} texel" if n == 1 else f"{n} texels"


def stage_uses_texture(stage: Stage) -> bool:
    colour, alpha = stage_ops(stage)
    inputs = {op[n] for op in (colour, alpha) for n in ("a", "b", "c", "d")}
    return bool(inputs & {"texture", "texture_alpha"})


def _member(data: Any, part: Any) -> bool:
    """Whether `part` names a member of the JSON object or an item of the JSON list `data`."""
    if isinstance(data, dict):
        return part in data
    return isinstance(data, list) and isinstance(part, int) and 0 <= part < len(data)


def _holds(data: Any, loc: tuple[Any, ...]) -> bool:
    """Whether the JSON value `data` has something at path `loc`."""
    for part in loc:
        if not _member(data, part):
            return False
        data = data[part]
    return True


def _drop(data: Any, loc: tuple[Any, ...]) -> bool:
    """Removes the object member at path `loc` (list items are kept); whether it was there."""
    if not _holds(data, loc[:-1]):
        return False
    for part in loc[:-1]:
        data = data[part]
    if isinstance(data, dict) and loc[-1] in data:
        del data[loc[-1]]
        return True
    return False
