"""The helpers every benchmark shares: the machine and GL renderer a figure names, medians of
interleaved runs, a process's resident memory."""

from __future__ import annotations

import os
import platform
import statistics
import time
from typing import Any


def machine() -> dict[str, Any]:

    return {
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
    }


def one_against_many(
    post: Any, one: dict[str, Any], many: list[dict[str, Any]], repeat: int
) -> tuple[float, float]:
    """Median seconds of posting `one` scene against posting each of `many`, in interleaved
    rounds after one warm round of each (programs compiled, caches filled)."""

    def run(docs: list[dict[str, Any]]) -> None:
        for d in docs:
            r = post("/v1/render", json=d)
            assert r.status_code == 200, r.text

    run([one])
    run(many)
    t_one: list[float] = []
    t_many: list[float] = []
    for _ in range(repeat):
        for docs, acc in (([one], t_one), (many, t_many)):  # interleaved: drift hits both
            t0 = time.perf_counter()
            run(docs)
            acc.append(time.perf_counter() - t0)
    return statistics.median(t_one), statistics.median(t_many)


def median_time(fn: Any, repeat: int) -> tuple[float, list[float]]:
    fn()  # warm
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def gl_info(renderer: Any) -> dict[str, Any]:
    from renderer.gl.context import jit_mode

    return {"gl_renderer": renderer.renderer, "jit": jit_mode(renderer.renderer)}


def where(r: dict[str, Any]) -> str:
    """The GL renderer, its JIT mode (llvmpipe) and the machine, for every report's first line."""
    return f"{r['gl_renderer']}, JIT {r.get('jit', '?')}; {r['processor']}, {r['cpus']} CPUs"


def rss_kib(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0
