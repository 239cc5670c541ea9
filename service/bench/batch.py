"""`toonlit bench batch`: 40 standard-like scenes through `toonlit batch` with the default
--jobs, --jobs 1 and --jobs 2, in alternating rounds (each a fresh output folder and process)."""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any


def run(repeat: int, scenes: int = 40) -> dict[str, Any]:
    from service.batch import default_jobs
    from service.bench.scenes import standard_scene_doc
    from service.bench.timing import machine

    work = Path(tempfile.mkdtemp(prefix="toonlit-bench-batch-"))
    try:
        src = work / "scenes"
        src.mkdir()
        for k in range(scenes):
            doc = standard_scene_doc()
            doc["lights"][0]["color"] = [255, (k * 6) % 256, 255, 255]
            (src / f"s{k:02d}.json").write_text(json.dumps(doc))
        exe = str(Path(sys.executable).parent / "toonlit")
        variants: dict[str, list[str]] = {
            "default": [],
            "jobs 1": ["--jobs", "1"],
            "jobs 2": ["--jobs", "2"],
        }
        times: dict[str, list[float]] = {k: [] for k in variants}
        for r in range(max(1, repeat)):
            for name, extra in variants.items():
                out = work / f"out-{r}-{name.replace(' ', '')}"
                t0 = time.perf_counter()
                subprocess.run(
                    [exe, "batch", str(src), "--out", str(out), *extra],
                    check=True,
                    capture_output=True,
                )
                times[name].append(time.perf_counter() - t0)
                shutil.rmtree(out)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    med = {k: statistics.median(v) for k, v in times.items()}
    return {
        "benchmark": "batch",
        "scenes": scenes,
        "default_jobs": default_jobs(scenes),
        "median_s": med,
        "scenes_per_s": {k: scenes / v for k, v in med.items()},
        "default_vs_jobs_1": med["jobs 1"] / med["default"],
        "goal_ratio": 1.0,
        "runs": max(1, repeat),
        "lp_num_threads": os.environ.get("LP_NUM_THREADS"),
        **machine(),
    }


def format_report(r: dict[str, Any]) -> str:
    per = ", ".join(
        f"{k} {v:.2f} s ({r['scenes_per_s'][k]:.1f} scenes/s)" for k, v in r["median_s"].items()
    )
    return (
        f"toonlit bench batch ({r['processor']}, {r['cpus']} CPUs; {r['scenes']} standard-like "
        f"scenes, medians of {r['runs']} alternating rounds, each run a fresh process)\n"
        f"  {per}\n"
        f"  the default (--jobs {r['default_jobs']} here) against --jobs 1: "
        f"{r['default_vs_jobs_1']:.2f}x the speed (goal >= {r['goal_ratio']:.1f}x on 2 cores)"
        + (
            "; the same configuration on this machine: the difference is the runs' spread"
            if r["default_jobs"] == 1
            else ""
        )
    )
