"""EGL context creation, in one place."""

from __future__ import annotations

import os
from typing import Any

from renderer.envflags import env_flag

JIT_OPTIMISE_ENV = "TOONLIT_JIT_OPTIMISE"
DEVICE_INDEX_ENV = "GLCONTEXT_DEVICE_INDEX"  # glcontext's own: which EGL device (default 0)


def configure_driver(environ: Any = None) -> None:
    """Set llvmpipe's JIT mode before the driver loads (it reads the variable once per process).

    By default toonlit asks gallivm for `GALLIVM_PERF=nopt`, Mesa's switch "to speed up shader
    compilation" (gallivm/lp_bld_init.c): LLVM runs only mem2reg and generates code at -O0, while
    the GLSL compiler's NIR passes, which do most of the optimising, still run. Measured on
    llvmpipe (LLVM 15, Mesa 22.3, 2 cores): a cache miss drops from about 51 to 24 ms, while
    renders take about 4% longer (0.86x-1.19x over the accuracy benchmark's GPU rows) and a
    million-vertex vertex stage 15-35% longer (docs/accuracy-tiers.md, Benchmarks). `TOONLIT_JIT_OPTIMISE=1`
    keeps the driver's optimising default, as does an explicit GALLIVM_PERF. Other drivers (a
    GPU's EGL) ignore the variable. A value that is not yes or no raises EnvError."""
    env = os.environ if environ is None else environ
    optimise = env_flag(JIT_OPTIMISE_ENV, env)  # checked even where GALLIVM_PERF decides
    if optimise or "GALLIVM_PERF" in env:
        return
    env["GALLIVM_PERF"] = "nopt"


def jit_environ(optimise: bool, environ: Any = None) -> dict[str, str]:
    """A copy of the environment for a child process that picks llvmpipe's JIT mode itself,
    whichever mode this process runs in: the default (nopt) or the optimising one."""
    env = os.environ if environ is None else environ
    out = {k: v for k, v in env.items() if k not in ("GALLIVM_PERF", JIT_OPTIMISE_ENV)}
    if optimise:
        out[JIT_OPTIMISE_ENV] = "1"
    return out


def jit_mode(gl_renderer: str) -> str:
    """llvmpipe's JIT mode, which the benchmarks print beside their figures; other drivers
    ignore the switch."""
    if "llvmpipe" not in gl_renderer:
        return "n/a"
    return os.environ.get("GALLIVM_PERF") or "driver default"


class GLUnavailable(RuntimeError):
    """No OpenGL context could be created; the message names the cause and the fix."""


def create_context() -> Any:
    """A headless OpenGL 3.3+ core context over EGL (Mesa llvmpipe without a GPU).

    The runtime names `libGL.so.1` / `libEGL.so.1` are passed explicitly: images without the
    -dev packages lack the unversioned names glcontext looks for by default
    (research/peers.md finding 4)."""
    try:
        import moderngl  # typed stubs misdescribe create_context's keywords
    except ImportError as e:  # pragma: no cover - a broken install
        raise GLUnavailable(f"moderngl is not importable: {e}") from None
    configure_driver()
    try:
        options: dict[str, Any] = {"backend": "egl", "libgl": "libGL.so.1", "libegl": "libEGL.so.1"}
        ctx = moderngl.create_context(standalone=True, **options)
    except Exception as e:
        device = os.environ.get(DEVICE_INDEX_ENV)
        if device is not None:
            # glcontext picks the EGL device by this variable (first device otherwise)
            fix = (
                f"{DEVICE_INDEX_ENV}={device!r} picks the EGL device: unset it for the first, "
                "or give an index the error's device count allows (from 0)."
            )
        else:
            fix = (
                "toonlit renders headless through EGL; install the system libraries with "
                "`apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri` (or run `make system` "
                "as root), or expose a GPU's EGL driver."
            )
        raise GLUnavailable(
            f"could not create an EGL OpenGL context ({type(e).__name__}: {e}). {fix}"
        ) from None
    if ctx.version_code < 330:
        version = ctx.info.get("GL_VERSION")
        ctx.release()
        raise GLUnavailable(f"OpenGL 3.3 core is needed; the context offers {version}")
    # One GC policy: objects are released explicitly, and whatever escapes is collected by
    # ctx.gc() on the GL thread after each render (moderngl's context_gc).
    ctx.gc_mode = "context_gc"
    return ctx


def renderer_name(ctx: Any) -> str:
    info = ctx.info
    return f"{info.get('GL_RENDERER', '?')} ({info.get('GL_VERSION', '?')})"
