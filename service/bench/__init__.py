"""Benchmarks (`toonlit bench NAME`): they print numbers; nothing here asserts a goal.

One module a benchmark (service/bench/NAME.py), each with `run(repeat)` for the report and
`format_report(report)` for its text; the helpers they share are in timing.py (the machine and GL
renderer every figure names, medians of interleaved runs) and scenes.py (the standard scene)."""

from __future__ import annotations

import importlib
from typing import Any

# the order `toonlit bench --help` lists them in; accuracy takes more options (cli.py)
NAMES = (
    "reference",
    "render",
    "specialise",
    "compile",
    "http",
    "finish",
    "encode",
    "batch",
    "frames",
    "stability",
    "placement",
    "page",
)


def module(which: str) -> Any:
    if which not in (*NAMES, "accuracy"):
        raise ValueError(f"no benchmark {which!r}")
    return importlib.import_module(f"service.bench.{which}")


def run(which: str, repeat: int) -> dict[str, Any]:
    report: dict[str, Any] = module(which).run(repeat)
    return report


def format_report(r: dict[str, Any]) -> str:
    text: str = module(r["benchmark"]).format_report(r)
    return text
