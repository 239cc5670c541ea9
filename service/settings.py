"""Service settings from the environment (prefix TOONLIT_), with a cached getter that tests
override by passing their own Settings to the app factory."""

from __future__ import annotations

import os
from functools import lru_cache

from pydantic import BaseModel, ConfigDict, Field

PREFIX = "TOONLIT_"


class Settings(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    body_limit: int = Field(32 * 1024 * 1024, gt=0, description="largest request body, bytes")
    max_vertices: int = Field(2_000_000, gt=0, description="most vertices in a mesh")
    max_triangles: int = Field(4_000_000, gt=0, description="most triangles in a mesh")
    max_pixels: int = Field(
        4096 * 4096, gt=0, description="most pixels in an image (width x height)"
    )
    render_timeout: float = Field(60.0, gt=0, description="seconds a render may take before 503")
    queue_size: int = Field(32, gt=0, description="renders waiting for the worker before 503")
    ubershader: bool = Field(
        False, description="render with the ubershader (a baseline, never the default)"
    )

    @classmethod
    def from_env(cls, environ: dict[str, str] | None = None) -> Settings:
        env = os.environ if environ is None else environ
        values: dict[str, str] = {}
        for name in cls.model_fields:
            key = PREFIX + name.upper()
            if key in env:
                values[name] = env[key]
        # the environment holds strings: validate them in lax mode
        return cls.model_validate({k: _coerce(cls, k, v) for k, v in values.items()})


def _coerce(cls: type[Settings], name: str, value: str) -> object:
    kind = cls.model_fields[name].annotation
    if kind is bool:
        return value.strip().lower() in ("1", "true", "yes", "on")
    if kind is int:
        return int(value)
    if kind is float:
        return float(value)
    return value


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    return Settings.from_env()
