"""Service settings from the environment (prefix TOONLIT_), with a cached getter that tests
override by passing their own Settings to the app factory."""

from __future__ import annotations

import os
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from renderer.budget import default_process_bytes
from renderer.envflags import EnvError, env_flag, parse_flag
from renderer.gl.context import JIT_OPTIMISE_ENV
from renderer.mesh import MeshLimits

PREFIX = "TOONLIT_"
# TOONLIT_ variables that are not Settings fields: read by the driver set-up (every command),
# the tests, the benchmark's child processes and the system set-up script
OTHER_NAMES = (
    JIT_OPTIMISE_ENV,
    "TOONLIT_SHARED",
    "TOONLIT_BENCH_CHILD",
    "TOONLIT_OPTIONAL_PACKAGES",
    "TOONLIT_FUZZ",  # the hostile-input fuzz test's mutation count
    "TOONLIT_BATCH_JOBS",  # set by batch in its workers (service.batch.runner.scene_memory)
)


class Settings(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    body_limit: int = Field(32 * 1024 * 1024, gt=0, description="largest request body, bytes")
    max_vertices: int = Field(2_000_000, gt=0, description="most vertices in a mesh")
    max_triangles: int = Field(4_000_000, gt=0, description="most triangles in a mesh")
    max_gltf_nodes: int = Field(
        50_000, gt=0, description="most nodes in a glTF model, checked before any traversal"
    )
    max_gltf_primitives: int = Field(
        100_000,
        gt=0,
        description="most primitives a glTF model places (each mesh node's primitives, times "
        "its instances), checked before any traversal",
    )
    max_gltf_accessors: int = Field(
        100_000, gt=0, description="most accessors in a glTF model, checked before any reading"
    )
    max_pixels: int = Field(
        4096 * 4096, gt=0, description="most pixels in an image (width x height)"
    )
    max_frames: int = Field(
        512,
        ge=1,
        le=512,
        description="most frames in a request (directions x animation times): 8 directions x "
        "3 clips x 12 frames fit; the memory budget bounds frames x pixels beside it",
    )
    max_dump_values: int = Field(
        10_000_000,
        gt=0,
        description="most numbers in a per-vertex dump (JSON and zip answers): about 35 "
        "(JSON) to 45 (zip) bytes each while the answer is built",
    )
    max_texture_size: int = Field(
        4096,
        gt=0,
        le=16384,
        description="largest texture image side, pixels (PNG, JPEG, WebP; a mesh's own images "
        "too): one 4096x4096 image holds 64 MiB decoded",
    )
    header_timeout: float = Field(
        10.0, gt=0, description="seconds a request's headers may take to arrive before a 408"
    )
    body_timeout: float = Field(
        30.0, gt=0, description="seconds a request's body may take to arrive before a 408"
    )
    keep_alive_timeout: float = Field(
        5.0, ge=1, description="seconds an idle kept-alive connection stays open"
    )
    shutdown_grace: float = Field(
        10.0,
        ge=0,
        description="seconds a SIGTERM waits for requests in flight before abandoning them",
    )
    render_timeout: float = Field(60.0, gt=0, description="seconds a render may take before 503")
    queue_size: int = Field(32, gt=0, description="renders waiting for the worker before 503")
    ubershader: bool = Field(
        False, description="render with the ubershader (a baseline, never the default)"
    )
    api_keys: str = Field(
        "",
        description="API keys, comma-separated; set, every route but the probes and the "
        "page needs Authorization: Bearer <key>",
    )
    api_key_file: str = Field("", description="a file of API keys, one a line (# comments)")
    metrics_require_key: bool = Field(True, description="with API keys set, /metrics needs one")
    rate_limit: str = Field(
        "",
        description="requests to /v1/ per API key (or address without keys), in the limits "
        "library's notation, e.g. 120/minute; empty: no limit",
    )
    cors_origins: str = Field(
        "",
        description="origins, comma-separated, whose browsers may call the API; empty: the "
        "service's own origin only. Other origins' POSTs are refused (403), forms included",
    )
    docs: bool = Field(False, description="serve Swagger UI at /docs (it loads from a CDN)")
    answer_cache_bytes: int = Field(
        64 * 1024 * 1024,
        ge=0,
        description="recent render answers kept in memory by entity tag, bytes; 0: none kept "
        "(ETag and If-None-Match still work)",
    )
    gl_workers: int = Field(
        1,
        ge=1,
        le=16,
        description="GL worker threads, each with its own GL context, taking renders from one "
        "queue (see docs/batch.md, Sizing)",
    )
    frame_cache_bytes: int = Field(
        32 * 1024 * 1024,
        ge=0,
        description="render targets and readback buffers each GL worker keeps between renders, "
        "bytes: a 4096x4096 final image needs 192 MiB to allocate nothing the second time",
    )
    png: Literal["fast", "small"] = Field(
        "fast",
        description="PNG answers: fast (ISA-L deflate, about 3x OpenImageIO's speed, similar "
        "bytes) or small (zlib level 6: about 0.6x the bytes at twice OpenImageIO's time)",
    )

    # 1.5 GiB: the largest render the other limits allow (4096x4096, all 7 images, a zip)
    # is charged 1.48 GB with its answer's bytes (service.render.charge_frames)
    request_memory_bytes: int = Field(
        1536 * 1024 * 1024,
        gt=0,
        description="memory one request's decoding may take, bytes: every count in a model that "
        "sizes an allocation (accessors, Draco and meshopt output, images by decoded size, "
        "frames x pixels) is charged against it before the allocation, and a request past "
        "it is a 413 naming the field (see docs/service.md, Hostile input and memory)",
    )
    memory_bytes: int = Field(
        default_factory=default_process_bytes,
        gt=0,
        description="memory the whole process grants to work in flight, bytes: every request's "
        "charges (frames, poses, textures, answers), batch scenes and the model store's decoded "
        "meshes together; a charge that does not fit beside the others is a 503 with "
        "Retry-After. Default: the cgroup's memory limit (a pod's) less a quarter (at least "
        "512 MiB), else 3 GiB (docs/service.md, The process budget)",
    )
    decode_workers: int = Field(
        2,
        ge=1,
        le=16,
        description="processes that decode Draco streams and JPEG, WebP and large PNG images, "
        "each decode under the request's time left and remaining memory budget; a decoder that "
        "crashes costs its request a 422, never the server",
    )
    decode_timeout: float = Field(
        10.0,
        gt=0,
        description="seconds one image or Draco decode may take in a decoder process, well "
        "below the render timeout: past it the request is a 422 naming the field and the "
        "process is replaced. Each client (API key, else address) uses at most all the "
        "decoder processes but one, so a slow image cannot hold them all",
    )
    tmpdir: str = Field(
        "",
        description="folder for the image decoder's temporary files; empty: the system's "
        "temporary folder (TMPDIR, else /tmp). A full one answers 507",
    )
    allowed_hosts: str = Field(
        "localhost,127.0.0.1,[::1],::1",
        description="Host names this service answers to, comma-separated (a name, or "
        "*.example.com for its subdomains, or * for any); other Host headers get a 400, before "
        "the same-origin check, so a DNS-rebound name cannot pass as the service's own origin",
    )
    trusted_proxies: str = Field(
        "",
        description="addresses of proxies whose X-Forwarded-For and X-Forwarded-Proto are "
        "believed, comma-separated (uvicorn's forwarded_allow_ips; * for any); empty: none, "
        "the peer's own address is the client's",
    )

    model_store_bytes: int = Field(
        256 * 1024 * 1024,
        ge=0,
        description="models kept by POST /v1/models and their decoded meshes, bytes; least "
        "recently used first out; 0: none kept (every mesh.model is a 404)",
    )
    model_store_tenant_bytes: int = Field(
        0,
        ge=0,
        description="one tenant's (API key's) share of the model store, bytes: its uploads "
        "evict its own models first and never more than this; 0: a quarter of the store when "
        "API keys are set, the whole store when the service is open (one tenant)",
    )

    @field_validator("tmpdir")
    @classmethod
    def _tmpdir(cls, v: str) -> str:
        if v and not Path(v).is_dir():
            raise ValueError(f"{v} is not a folder")
        return v

    @field_validator("rate_limit")
    @classmethod
    def _limit(cls, v: str) -> str:
        if v:
            from limits import parse

            try:
                parse(v)
            except ValueError:
                raise ValueError(f"{v!r} is not a rate such as 120/minute") from None
        return v

    @field_validator("api_key_file")
    @classmethod
    def _key_file(cls, v: str) -> str:
        if v and not Path(v).is_file():
            raise ValueError(f"{v} is not a readable file")
        return v

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> Settings:
        """The settings the TOONLIT_ variables give. Every bad value is refused at once, each
        named with its variable (EnvError), rather than a traceback or a silent default."""
        env = os.environ if environ is None else environ
        values: dict[str, object] = {}
        problems: list[str] = []
        try:
            env_flag(JIT_OPTIMISE_ENV, env)  # the driver reads it later, on the GL thread
        except EnvError as e:
            problems.append(str(e))
        for name in cls.model_fields:
            key = env_name(name)
            if key in env:
                try:
                    values[name] = _coerce(cls, name, env[key])
                except EnvError as e:
                    problems.append(str(e))
        try:
            settings = cls.model_validate(values)
        except ValidationError as e:
            for err in e.errors():
                name = str(err["loc"][0]) if err["loc"] else ""
                problems.append(f"{env_name(name)}={env.get(env_name(name))!r}: {err['msg']}")
        if problems:
            raise EnvError("; ".join(problems))
        return settings


def comma_list(text: str) -> list[str]:
    """A comma-separated setting's entries, trimmed, empty ones left out."""
    return [part.strip() for part in text.split(",") if part.strip()]


def mesh_limits(settings: Settings, deadline: float | None = None) -> MeshLimits:
    """The loader's limits these settings give (the mesh, and the glTF work before it)."""
    return MeshLimits(
        settings.max_vertices,
        settings.max_triangles,
        max_nodes=settings.max_gltf_nodes,
        max_primitives=settings.max_gltf_primitives,
        max_accessors=settings.max_gltf_accessors,
        deadline=deadline,
    )


def env_name(field: str) -> str:
    return PREFIX + field.upper()


def unknown_names(environ: Mapping[str, str] | None = None) -> list[str]:
    """TOONLIT_ variables that nothing reads: most likely misspelt settings."""
    env = os.environ if environ is None else environ
    known = {env_name(f) for f in Settings.model_fields} | set(OTHER_NAMES)
    return sorted(k for k in env if k.startswith(PREFIX) and k not in known)


def _coerce(cls: type[Settings], name: str, value: str) -> object:
    kind = cls.model_fields[name].annotation
    key = env_name(name)
    if kind is bool:
        return parse_flag(key, value)
    try:
        if kind is int:
            return int(value)
        if kind is float:
            return float(value)
    except ValueError:
        number = "a whole number" if kind is int else "a number"
        raise EnvError(f"{key}={value!r} is not {number}") from None
    return value


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    return Settings.from_env()
