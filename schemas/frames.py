"""The scene document's frames over time and sprite finishes: the animation sampled (one time,
several, or N over the clip), the turntable, the sheet's layout, pixel art and the outline."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator
from pydantic_core import PydanticCustomError

from schemas.base import MAX_ANIMATION_TIME, MAX_FRAMES, MAX_SHEET_SIZE, RGBA8, Model


class Outline(Model):
    """An ink line around the silhouette, and with `crease_angle` along creases and material
    boundaries, of a constant width in pixels at any distance."""

    color: RGBA8 | Literal["material"] = Field(
        default_factory=lambda: [0, 0, 0, 255],
        description="the ink; material (lines): each line pixel takes the lit colour of the "
        "surface it outlines, darkened (x 0.45), as anime line art colours its lines",
    )
    width: Annotated[float, Field(gt=0.0, le=64.0, allow_inf_nan=False)] = Field(
        default=2.0, description="pixels"
    )
    method: Literal["hull", "screen", "silhouette", "lines"] = Field(
        default="hull",
        description="lines: a screen-space line exactly `width` pixels wide (a jump flood "
        "from the depth, normal and material discontinuities): closed around the figure on "
        "any background, inner lines along contours, creases (crease_angle, default 60) and "
        "material boundaries with `inner`, no blob where parts overlap; "
        "hull: back faces pushed out along the normal in clip space, the console "
        "technique (cheapest; needs smooth normals, its creases are the mesh's edges); screen: "
        "a pass over eye-space position, face normal and material id (exact width, inner "
        "silhouettes and creases of any mesh, at the cost of two full-screen passes); "
        "silhouette: a ring `width` pixels thick (rounded) outside the figure (its alpha "
        "mask on a transparent background, else the pixels the mesh covers), after any "
        "pixel_art downscale, with no ink inside the figure: the clean line sprite art uses",
    )
    crease_angle: Annotated[float, Field(gt=0.0, lt=180.0, allow_inf_nan=False)] | None = Field(
        default=None,
        description="degrees: lines also where the surface bends by more than this, and where "
        "one material meets another; absent: the silhouette only",
    )

    width_by_depth: bool = Field(
        default=False,
        description="lines: the width holds at the nearest point of the framed bounds and "
        "thins with distance (width x nearest depth / the line's depth, at least 1 px), as "
        "a pen's line recedes; the other methods keep one width",
    )
    inner: bool = Field(
        default=True,
        description="lines: also the lines inside the figure (contours where one part lies "
        "over another, creases, material boundaries); false: the outer silhouette only",
    )

    def rgba(self) -> list[int]:
        """The ink as RGBA (material: black, which the lines method recolours)."""
        return [0, 0, 0, 255] if self.color == "material" else list(self.color)

    @model_validator(mode="after")
    def _silhouette(self) -> Outline:
        if self.method == "silhouette" and self.crease_angle is not None:
            raise PydanticCustomError(
                "silhouette_creases", "crease_angle: the silhouette method draws no creases"
            )
        return self


class PixelArt(Model):
    """A sprite's finish: rendered `downscale` times larger and reduced by each block's
    majority colour (never a blur), alpha made binary, colours limited."""

    downscale: Annotated[int, Field(ge=1, le=8)] = Field(
        default=1,
        description="render k times the image's size, then keep each k x k block's most "
        "frequent colour (ties: the first in the block's row-major order)",
    )
    alpha_threshold: Annotated[int, Field(ge=0, le=255)] = Field(
        default=128, description="alpha at or above it becomes 255, below it 0 (and clear)"
    )
    palette: (
        Annotated[int, Field(ge=0, le=256)]
        | Annotated[
            list[
                Annotated[
                    list[Annotated[int, Field(ge=0, le=255)]], Field(min_length=3, max_length=3)
                ]
            ],
            Field(min_length=1, max_length=256),
        ]
    ) = Field(
        default=0,
        description="at most this many colours (Pillow's median cut, dithering off), chosen "
        "once over every frame of a sheet so that no colour flickers; or the colours "
        "themselves, [[r, g, b], ...], each pixel taking the nearest in OKLab; 0: no limit",
    )

    @field_validator("palette")
    @classmethod
    def _palette(cls, v: int | list[list[int]]) -> int | list[list[int]]:
        if v == 1:
            raise ValueError("a palette of 1 colour draws nothing: give 0 (no limit) or 2 to 256")
        return v


class Turntable(Model):
    """Frames around the vertical axis through the model's centre, at a constant distance (the
    bounding sphere's fit), from `azimuth` on in equal steps."""

    frames: Annotated[int, Field(ge=1, le=MAX_FRAMES)] = 8
    elevation: Annotated[float, Field(ge=-89.0, le=89.0, allow_inf_nan=False)] = 20.0
    azimuth: Annotated[float, Field(ge=-360.0, le=360.0, allow_inf_nan=False)] = Field(
        default=0.0, description="degrees of the first frame, about +y from +z towards +x"
    )


AnimationTime = Annotated[
    float, Field(ge=-MAX_ANIMATION_TIME, le=MAX_ANIMATION_TIME, allow_inf_nan=False)
]


class Clip(Model):
    """One clip of a sheet of several (animation.clips): which clip, and its times."""

    name: Annotated[str, Field(min_length=1, max_length=256)] | None = Field(
        default=None, description="the clip by its glTF name (unnamed: clip<i>)"
    )
    index: Annotated[int, Field(ge=0)] | None = Field(default=None, description="the clip by index")
    frames: Annotated[int, Field(ge=1, le=MAX_FRAMES)] | None = Field(
        default=None, description="N times evenly over the clip, its end left out"
    )
    times: Annotated[list[AnimationTime], Field(min_length=1, max_length=MAX_FRAMES)] | None = (
        Field(default=None, description="the clip's times, seconds")
    )

    @model_validator(mode="after")
    def _one_each(self) -> Clip:
        if (self.name is None) == (self.index is None):
            raise PydanticCustomError("clip_which", "give the clip's name or its index (one)")
        if (self.frames is None) == (self.times is None):
            raise PydanticCustomError("clip_times", "give the clip's frames or its times (one)")
        return self

    def sampled(self) -> int:
        return len(self.times) if self.times is not None else self.frames or 1


class Animation(Model):
    index: Annotated[int, Field(ge=0)] = 0
    name: Annotated[str, Field(min_length=1, max_length=256)] | None = Field(
        default=None,
        description="the clip by its glTF name instead of its index (an unnamed clip is "
        "clip<i>, as sheets tag it); a name the model lacks is a 422 that lists its clips",
    )
    time: AnimationTime = Field(
        default=0.0, description="seconds; clamped to the animation's range (a warning)"
    )
    times: Annotated[list[AnimationTime], Field(min_length=1, max_length=MAX_FRAMES)] | None = (
        Field(
            default=None,
            description="several times (seconds), one frame each: crossed with views or a "
            "turntable, one request renders directions x times",
        )
    )
    frames: Annotated[int, Field(ge=1, le=MAX_FRAMES)] | None = Field(
        default=None,
        description="N times evenly over the clip, its end left out (so that a loop loops)",
    )
    clips: Annotated[list[Clip], Field(min_length=1, max_length=64)] | None = Field(
        default=None,
        description="several clips in one sheet, each with its frames or times: their cells "
        "follow one another (each clip's directions a row each), tagged <clip>_<direction>; "
        "instead of index, name, time, times and frames",
    )
    in_place: bool = Field(
        default=False,
        description="remove root motion: the root's world horizontal position (x, z) is held at "
        "its value at the first sampled time, so a walk walks on the spot; its height (a jump) "
        "is kept, both in the world (the root's parents' transforms counted). The root is the "
        "node nearest the scene's root whose translation the animation drives",
    )

    @model_validator(mode="after")
    def _one_way(self) -> Animation:
        if "index" in self.model_fields_set and self.name is not None:
            raise PydanticCustomError(
                "animation_clip", "give the clip's index or its name, not both"
            )
        if self.clips is not None:
            beside = [
                f
                for f in ("index", "name", "time", "times", "frames")
                if f in self.model_fields_set
            ]
            if beside:
                raise PydanticCustomError(
                    "animation_clips",
                    f"clips names each clip and its times: leave out {' and '.join(beside)}",
                )
            seen: dict[str | int, int] = {}
            for k, c in enumerate(self.clips):
                which: str | int = c.name if c.name is not None else c.index or 0
                if which in seen:
                    raise PydanticCustomError(
                        "animation_clips",
                        f"clips {seen[which]} and {k} are the same clip ({which!r}): their "
                        "tags would collide",
                    )
                seen[which] = k
            return self
        given = [f for f in ("time", "times", "frames") if f in self.model_fields_set]
        if len(given) > 1:
            raise PydanticCustomError(
                "animation_times", f"give one of time, times and frames, not {' and '.join(given)}"
            )
        return self

    def sampling(self) -> bool:
        """Whether several times are asked for (times, frames or clips): frames over time."""
        return self.times is not None or self.frames is not None or self.clips is not None

    def sampling_field(self) -> str:
        """The field that asks for the request's times (where a 422 on their count points)."""
        return "clips" if self.clips is not None else "times" if self.times else "frames"

    def sampled(self) -> int:
        """How many times the animation is sampled (1 for `time`), over every clip."""
        if self.clips is not None:
            return sum(c.sampled() for c in self.clips)
        if self.times is not None:
            return len(self.times)
        return self.frames if self.frames is not None else 1


MIN_FPS = 1000 / 65535

FORWARD = {"+z": 0.0, "+x": 90.0, "-z": 180.0, "-x": 270.0}


class ModelFacing(Model):
    """Which way the model faces: glTF's front is +Z; a model made facing elsewhere names it,
    so that a sheet's `S` is still its front."""

    forward: (
        Literal["+z", "+x", "-x", "-z"]
        | Annotated[float, Field(ge=-360.0, le=360.0, allow_inf_nan=False)]
    ) = Field(
        default="+z",
        description="where the model's front faces: an axis, or an azimuth in degrees about +y "
        "from +z towards +x; sheets name directions from it (S: the front towards the viewer)",
    )

    def azimuth(self) -> float:
        f = self.forward
        return FORWARD[f] if isinstance(f, str) else float(f) % 360.0


class Sheet(Model):
    """The sprite sheet's layout (several frames): rows are directions and columns times by
    default."""

    columns: Annotated[int, Field(ge=1, le=MAX_FRAMES)] | None = Field(
        default=None, description="cells a row; default: the request's times, else a square grid"
    )
    padding: Annotated[int, Field(ge=0, le=64)] = Field(
        default=0, description="transparent pixels around and between cells"
    )
    trim: bool = Field(
        default=False,
        description="crop every cell to the union of all cells' content, so that the pivot "
        "holds across cells",
    )
    # an animated PNG holds a frame at most 65.535 s (a 16-bit delay in milliseconds)
    fps: Annotated[float, Field(ge=MIN_FPS, le=1000.0, allow_inf_nan=False)] | None = Field(
        default=None,
        description="frames a second in sheet.json and the animated PNGs, overriding the "
        "clip's own timing (the gaps between the sampled times); at least 1000/65535 (a frame "
        "at most 65.535 s, as long as an animated PNG holds one)",
    )
    max_size: Annotated[int, Field(ge=16, le=MAX_SHEET_SIZE)] = Field(
        default=4096,
        description="the widest and tallest a sheet image may be: rows wrap within it, and "
        "cells past it continue on further pages, sprite_sheet_2.png, sprite_sheet_3.png, ... "
        "(a clip's cells kept on one page where they fit one), which every format names",
    )
    maps: Annotated[list[Literal["normal", "depth"]], Field(max_length=2)] = Field(
        default_factory=list,
        description="sheets of the same cells for 2D lighting: normal, sprite_sheet_normal.png "
        "(view-space normals as RGB = n * 0.5 + 0.5, x right, y up, z towards the viewer, the "
        "sheet's alpha); depth, sprite_sheet_depth.png (16-bit grey, 0 at the near side of the "
        "framed bounds to 65535 at the far side and the background)",
    )
    pivot: (
        Literal["center", "bottom_center", "ground"]
        | Annotated[
            list[Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]],
            Field(min_length=2, max_length=2),
        ]
    ) = Field(
        default="center",
        description="each cell's pivot in the sheet's files: center, bottom_center, [x, y] as "
        "fractions of the cell from its top left, or ground: the point on the ground under the "
        "model's root (its animated root node, held with in_place; else the centre of its "
        "bounds), which a turntable orbits, so that it is one pixel in every direction and "
        "time and a standing character's feet land on it. Default: ground when the request "
        "samples animation times, else center",
    )

    @field_validator("maps")
    @classmethod
    def _maps(cls, v: list[str]) -> list[str]:
        if len(set(v)) != len(v):
            raise ValueError(f"each map once, got {v}")
        return v
