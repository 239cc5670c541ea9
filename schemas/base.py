"""What every model of the scene document shares: the bounds (semantics.md section 9), the
value types, the strict base model and the error helper."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field
from pydantic_core import InitErrorDetails, PydanticCustomError

MAX_LIGHTS = 8
MAX_TEXGENS = 8
MAX_TEXTURES = 8
MAX_STAGES = 8
MAX_IMAGE_SIZE = 4096
MAX_TEXTURE_SIZE = 1024
MAX_MESH_COORD = 1e6
MAX_LIGHT_POSITION = 1e7
MAX_COEFFICIENT = 1e6
MAX_BUILTIN_DETAIL = 8
MAX_CAMERA_COORD = 1e7
MAX_MORPH_TARGETS = 1024
MAX_MORPH_WEIGHT = 1e3
MAX_ANIMATION_TIME = 1e6
# a request's frames (directions x times) at most: the schema's bound; the service's
# TOONLIT_MAX_FRAMES may lower it, and the memory budget bounds frames x pixels
MAX_FRAMES = 512
# the largest sheet image (sheet.max_size): 16384 is the texture size most GPUs load
MAX_SHEET_SIZE = 16384

Byte = Annotated[int, Field(ge=0, le=255)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
RGBA8 = Annotated[list[Byte], Field(min_length=4, max_length=4)]
Vec3 = Annotated[list[Finite], Field(min_length=3, max_length=3)]
Vec2 = Annotated[list[Finite], Field(min_length=2, max_length=2)]
Coefficients = Annotated[
    list[Annotated[float, Field(allow_inf_nan=False, ge=-MAX_COEFFICIENT, le=MAX_COEFFICIENT)]],
    Field(min_length=3, max_length=3),
]

LightIndex = Annotated[int, Field(ge=0, le=MAX_LIGHTS - 1)]
ChannelName = Literal["color0", "alpha0", "color1", "alpha1"]
CHANNEL_NAMES: tuple[ChannelName, ...] = ("color0", "alpha0", "color1", "alpha1")
ImageName = Literal["final", "color0", "alpha0", "color1", "alpha1", "texcoord0", "texel0"]
StageInput = Literal[
    "prev",
    "texture",
    "raster",
    "konst",
    "one",
    "half",
    "zero",
    # Colour-op only: the alpha of an input broadcast to RGB (the TEV's *_ALPHA colour inputs),
    # e.g. to add a specular ALPHA0 channel onto the colour (seed [0077]).
    "prev_alpha",
    "texture_alpha",
    "raster_alpha",
    "konst_alpha",
]
ALPHA_ONLY_INVALID = ("prev_alpha", "texture_alpha", "raster_alpha", "konst_alpha")


class Model(BaseModel):
    # strict: "1" is not a number and 1.5 is not a colour; floats still accept integers.
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


def _error(loc: tuple[str | int, ...], msg: str, value: Any = None) -> InitErrorDetails:
    return {
        "type": PydanticCustomError("value_error", "{msg}", {"msg": msg}),
        "loc": loc,
        "input": value,
    }


def _norm(v: list[float]) -> float:
    return math.sqrt(sum(x * x for x in v))


MAX_SHADOW_MAP = 4096


class ShadowOptions(Model):
    """How a light's cast shadows are drawn (an extension beyond the patent, at the pixel
    rate): a depth map from the light, compared with a bias and filtered by a PCF kernel."""

    size: Annotated[int, Field(ge=256, le=MAX_SHADOW_MAP)] | None = Field(
        default=None,
        description="the depth map's side in texels, 256-4096; default twice the image's "
        "larger side as drawn (pixel art's downscale included), within 256-4096",
    )
    pcf: Literal[1, 3, 5] = Field(
        default=3,
        description="the filter kernel's side in texels: 1 a hard edge, 3 or 5 softened "
        "(the term is the share of taps that see the light)",
    )
    bias: Annotated[float, Field(ge=0.0, le=16.0, allow_inf_nan=False)] = Field(
        default=3.0,
        description="the depth bias in map texels (3: no acne on the shared models' smooth "
        "curved surfaces, where 1 left specks near the terminator), beside the slope term (kernel radius + "
        "1/2) x tan(angle between normal and light), tan at most 9.95",
    )
