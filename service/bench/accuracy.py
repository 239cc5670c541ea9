"""`toonlit bench accuracy`: what accuracy costs in time, per tier and lighting rate, side by side.

For each scene of the suite and each (accuracy, lighting_rate): the median time per stage over
warm runs (the tiers of a scene take turns run by run), the per-vertex error against the CPU reference (8-bit units), and the image's PSNR and
share of differing pixels against the reference-accuracy, vertex-rate image. Writes a Markdown
table, a plot (time against error) and the raw figures as JSON.
"""

from __future__ import annotations

import json
import math
import platform
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from renderer import gx
from renderer.gl import GLRenderer
from renderer.scene import CHANNELS
from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from service.bench.scenes import standard_scene_doc
from service.bench.timing import gl_info, machine
from service.render import STAGES, render_scene

# the repository's examples (this file is service/bench/accuracy.py)
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
TIERS = (
    ("fast", "vertex"),
    ("hardware", "vertex"),
    ("reference", "vertex"),
    ("fast", "pixel"),
    ("hardware", "pixel"),
    ("reference", "pixel"),
)


@dataclass
class SuiteScene:
    name: str
    doc: dict[str, Any]
    base_dir: Path | None = None


def suite(tiny: bool = False) -> list[SuiteScene]:
    std = standard_scene_doc()
    if tiny:
        small = {
            **std,
            "mesh": {"builtin": "sphere", "detail": 2},
            "image": {"width": 64, "height": 64},
        }
        return [SuiteScene("tiny sphere", small)]

    def example(name: str) -> dict[str, Any]:
        doc: dict[str, Any] = json.loads((EXAMPLES / f"{name}.json").read_text())
        return doc

    duck = example("textured_duck")
    knot = example("eight_lights_knot")
    cube = example("pixel_rate_cube")
    for d in (duck, knot, cube):
        d["image"] = {**d.get("image", {}), "width": 512, "height": 512}
    big = json.loads(json.dumps(std))
    big["image"] = {"width": 1024, "height": 1024}
    return [
        SuiteScene("standard sphere (detail 5, 512²)", std),
        SuiteScene("textured Duck (2,399 vertices)", duck, EXAMPLES),
        SuiteScene("knot, 8 lights in 4 channels", knot),
        SuiteScene("coarse cube (24 vertices)", cube),
        SuiteScene("standard sphere at 1024²", big),
        # a look lights per pixel by default (look.rate): its cost beside the vertex rate
        SuiteScene(
            "cel look, Milk Truck (3,564 vertices)",
            {
                "mesh": {"file": "models/CesiumMilkTruck.glb"},
                "image": {"width": 512, "height": 512, "cull": "material"},
                "camera": {"view": "three_quarter"},
                "look": {"kind": "cel"},
            },
            EXAMPLES,
        ),
    ]


def _scene(s: SuiteScene, accuracy: str, rate: str, vertices: bool) -> Any:
    doc = {
        **s.doc,
        "accuracy": accuracy,
        "lighting_rate": rate,
        "outputs": {"images": ["final"], "vertices": vertices, "vertex_detail": False},
    }
    return to_render_scene(parse_scene(doc, allow_file=True), base_dir=s.base_dir)


def vertex_error(
    values: gx.VertexResult, reference: gx.VertexResult, fast: bool
) -> dict[str, float]:
    """Max and mean absolute difference in 8-bit units, and the share of components that differ
    (by more than half a level, so the fast tier's floats count only real departures)."""
    diffs = []
    for name in CHANNELS:
        a = values.channels[name].out * (255.0 if fast else 1.0)
        diffs.append(np.abs(a - reference.channels[name].out).ravel())
    d = np.concatenate(diffs)
    return {"max": float(d.max()), "mean": float(d.mean()), "share": float((d > 0.5).mean())}


def image_error(image: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    diff = image.astype(np.float64) - reference.astype(np.float64)
    mse = float((diff**2).mean())
    psnr = math.inf if mse == 0 else 10 * math.log10(255.0**2 / mse)
    return {"psnr": psnr, "share": float(np.any(diff != 0, axis=2).mean())}


def run(repeat: int = 7, tiny: bool = False, out: Path | None = None) -> dict[str, Any]:
    renderer = GLRenderer()
    rows = []
    for s in suite(tiny):
        ref_scene = _scene(s, "reference", "vertex", True)
        cpu = gx.evaluate(ref_scene)
        reference_image = renderer.render(ref_scene).images["final"]
        runs: dict[tuple[str, str], dict[str, list[float]]] = {}
        for accuracy, rate in TIERS:
            render_scene(_scene(s, accuracy, rate, False), renderer)  # warm: compile, caches
            runs[(accuracy, rate)] = {k: [] for k in (*STAGES, "total")}
        # the tiers take turns, run by run, so that drift on a shared machine hits them alike
        # and the ratios between them hold within one run
        for _ in range(repeat):
            for accuracy, rate in TIERS:
                t0 = time.perf_counter()
                scene = _scene(s, accuracy, rate, False)  # decode: validation, mesh, registers
                t = render_scene(scene, renderer, (time.perf_counter() - t0) * 1e3).timings_ms
                stage_runs = runs[(accuracy, rate)]
                for k in STAGES:
                    stage_runs[k].append(t[k])
                stage_runs["total"].append(sum(t[k] for k in STAGES))
        for accuracy, rate in TIERS:
            timed = _scene(s, accuracy, rate, True)
            frame = renderer.render(timed)
            assert frame.vertices is not None
            verr = vertex_error(frame.vertices, cpu, accuracy == "fast")
            ierr = image_error(frame.images["final"], reference_image)
            rows.append(
                {
                    "scene": s.name,
                    "accuracy": accuracy,
                    "lighting_rate": rate,
                    "vertices": timed.mesh.vertex_count,
                    "image": f"{timed.image.width}x{timed.image.height}",
                    "median_ms": {
                        k: statistics.median(v) for k, v in runs[(accuracy, rate)].items()
                    },
                    "vertex_error": verr,
                    "image_error": ierr,
                }
            )
    import moderngl
    import OpenImageIO

    report: dict[str, Any] = {
        "benchmark": "accuracy",
        "runs": repeat,
        **gl_info(renderer),
        "versions": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "moderngl": getattr(moderngl, "__version__", "?"),
            "OpenImageIO": OpenImageIO.__version__,
        },
        **machine(),
        "rows": rows,
        "goals": goals(rows),
    }
    renderer.release()
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "accuracy.json").write_text(json.dumps(report, indent=1, default=_json_float))
        (out / "accuracy.md").write_text(markdown(report))
        try:
            plot(report, out / "accuracy.png")
        except ImportError:
            # matplotlib is the bench extra: the image ships without it
            print(
                "toonlit bench accuracy: no plot (accuracy.png) without matplotlib: "
                "pip install 'toonlit[bench]'",
                file=sys.stderr,
            )
    return report


def _json_float(x: Any) -> Any:
    return str(x)


def goals(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The issue's goals on the first (standard) scene."""
    first = rows[0]["scene"]
    t = {
        (r["accuracy"], r["lighting_rate"]): r["median_ms"]["total"]
        for r in rows
        if r["scene"] == first
    }
    return {
        "scene": first,
        "hardware_over_fast": t[("hardware", "vertex")] / t[("fast", "vertex")],
        "reference_over_hardware": t[("reference", "vertex")] / t[("hardware", "vertex")],
        "pixel_over_vertex_hardware": t[("hardware", "pixel")] / t[("hardware", "vertex")],
        "limits": {
            "hardware_over_fast": 1.15,
            "reference_over_hardware": 3.0,
            "pixel_over_vertex_hardware": 1.3,
        },
    }


def _psnr(x: float) -> str:
    return "∞" if math.isinf(x) else f"{x:.1f}"


def markdown(report: dict[str, Any]) -> str:
    lines = [
        f"Machine: {report['processor']}, {report['cpus']} CPUs; GL renderer: {report['gl_renderer']}, "
        f"JIT {report.get('jit', '?')}; "
        + ", ".join(f"{k} {v}" for k, v in report["versions"].items())
        + f". Medians of {report['runs']} warm runs, the tiers of a scene taking turns, ms.",
        "",
        "| scene | accuracy | rate | decode | lighting | raster | readback | encode | total "
        "| vertex err max / mean | vertex comps differing | image PSNR dB | pixels differing |",
        "|---|---|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|",
    ]
    for r in report["rows"]:
        m, v, i = r["median_ms"], r["vertex_error"], r["image_error"]
        lines.append(
            f"| {r['scene']} | {r['accuracy']} | {r['lighting_rate']} | "
            + " | ".join(f"{m[k]:.2f}" for k in (*STAGES, "total"))
            + f" | {v['max']:.2f} / {v['mean']:.3f} | {100 * v['share']:.2f}% | {_psnr(i['psnr'])} | {100 * i['share']:.2f}% |"
        )
    g = report["goals"]
    lim = g["limits"]
    lines += [
        "",
        f"Goals on the {g['scene']}: hardware / fast = {g['hardware_over_fast']:.2f} (goal <= {lim['hardware_over_fast']}), "
        f"reference / hardware = {g['reference_over_hardware']:.2f} (goal <= {lim['reference_over_hardware']}), "
        f"pixel / vertex rate (hardware) = {g['pixel_over_vertex_hardware']:.2f} (goal <= {lim['pixel_over_vertex_hardware']}).",
        "",
        "Vertex errors are against the CPU reference in 8-bit units (the pixel rate's dump is the "
        "vertex stage's); image errors against the reference-accuracy, vertex-rate image. Lighting "
        "of the GPU tiers runs inside the draw and is counted under raster.",
    ]
    return "\n".join(lines) + "\n"


def plot(report: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    scenes = list(dict.fromkeys(r["scene"] for r in report["rows"]))
    cols = min(3, len(scenes))
    nrows = (len(scenes) + cols - 1) // cols
    fig, axes = plt.subplots(nrows, cols, figsize=(4.4 * cols, 3.4 * nrows + 0.8), squeeze=False)
    flat = [ax for row in axes for ax in row]
    for ax in flat[len(scenes) :]:
        ax.axis("off")
    markers = {"fast": "o", "hardware": "s", "reference": "D"}
    colours = {"vertex": "#7a4fa0", "pixel": "#d0703a"}
    for ax, scene in zip(flat, scenes, strict=False):
        for r in (r for r in report["rows"] if r["scene"] == scene):
            share = 100 * r["image_error"]["share"]
            ax.scatter(
                r["median_ms"]["total"],
                share,
                marker=markers[r["accuracy"]],
                color=colours[r["lighting_rate"]],
                s=60,
                label=f"{r['accuracy']}, {r['lighting_rate']}",
            )
        ax.set_title(scene, fontsize=9)
        ax.set_xlabel("median time per render (ms)")
        ax.set_ylabel("pixels differing from reference/vertex (%)")
        ax.set_xscale("log")
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.grid(alpha=0.3, which="both")
    handles, labels = flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=6, fontsize=8)
    fig.suptitle(
        f"toonlit: time against error per tier and rate ({report['gl_renderer'].split(' (')[0]})",
        fontsize=10,
    )
    fig.tight_layout(rect=(0, 0.06, 1, 0.95))
    fig.savefig(path, dpi=90)
    plt.close(fig)


def format_report(report: dict[str, Any]) -> str:
    return markdown(report)
