"""Programs: compiled from the key's generated GLSL on first use and kept per context, least
recently used dropped first."""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

from renderer import shadergen
from renderer.shadergen import ShaderKey


@dataclass
class CacheStats:
    hits: int = 0
    misses: int = 0
    compile_ms: list[float] = field(default_factory=list)


class ProgramCache:
    """Programs keyed by (shader key, host settings); least recently used evicted. Called
    inside GLRenderer._per_render, which has made the context current."""

    def __init__(self, ctx: Any, capacity: int = 128) -> None:
        self.ctx = ctx
        self.capacity = capacity
        self.programs: OrderedDict[tuple[ShaderKey, str], Any] = OrderedDict()
        self.stats = CacheStats()

    def get(self, key: ShaderKey, host: str = "") -> Any:
        ident = (key, host)  # frozen dataclasses: hashing them is cheaper than serialising
        prog = self.programs.get(ident)
        if prog is not None:
            self.stats.hits += 1
            self.programs.move_to_end(ident)
            return prog
        self.stats.misses += 1
        t0 = time.perf_counter()
        src = shadergen.generate(key)
        prog = self.ctx.program(
            vertex_shader=src.vertex,
            fragment_shader=src.fragment,
            varyings=list(src.varyings) if src.varyings else (),
        )
        self.stats.compile_ms.append((time.perf_counter() - t0) * 1e3)
        self.programs[ident] = prog
        while len(self.programs) > self.capacity:
            self.programs.popitem(last=False)  # released by the next ctx.gc()
        return prog

    def clear(self) -> None:
        self.programs.clear()


def make_current(ctx: Any) -> None:
    """Make `ctx` the thread's current context. GL calls go to whichever context is current,
    and creating or releasing another context in the thread changes that; moderngl does not
    switch back by itself, so a renderer's draws would reach the other context's objects (or
    fail). Entering without leaving: moderngl's exit leaves no context current, even when
    nested. About 1 us where `ctx` is current already."""
    ctx.__enter__()
