"""`toonlit bench encode`: the PNG writer's modes against OpenImageIO's writer at the settings
toonlit used before (level 3, rows unfiltered), on toonlit's own images, interleaved."""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from schemas.boundary import to_render_scene
from schemas.parse import parse_scene


def oiio_png(pixels: NDArray[np.uint8]) -> bytes:
    """The encoder before renderer/png.py, kept here as the baseline."""
    import OpenImageIO as oiio

    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, "uint8")
    spec.attribute("oiio:UnassociatedAlpha", 1)
    spec.attribute("png:compressionLevel", 3)
    spec.attribute("png:filter", 8)  # libpng's PNG_FILTER_NONE
    with tempfile.TemporaryDirectory(prefix="toonlit-", dir="/dev/shm") as tmp:
        path = str(Path(tmp) / "out.png")
        out = oiio.ImageOutput.create(path)
        assert out is not None
        out.open(path, spec)
        out.write_image(np.ascontiguousarray(pixels))
        out.close()
        return Path(path).read_bytes()


def _images() -> dict[str, NDArray[np.uint8]]:
    from renderer.gl import GLRenderer
    from service.bench.scenes import preview_scene_doc, standard_scene_doc

    renderer = GLRenderer()
    out = {}
    for name, doc, size in (
        ("standard 512", standard_scene_doc(), 512),
        ("standard 2048", standard_scene_doc(), 2048),
        ("demo knot 512", preview_scene_doc(), 512),
    ):
        doc = {
            **doc,
            "image": {**doc.get("image", {}), "width": size, "height": size},
            "outputs": {"images": ["final"], "vertices": False},
        }
        frame = renderer.render(to_render_scene(parse_scene(doc)))
        out[name] = np.ascontiguousarray(frame.images["final"])
    renderer.release()
    return out


def run(repeat: int) -> dict[str, Any]:
    from renderer import png
    from service.bench.timing import machine

    def fast(p: NDArray[np.uint8]) -> bytes:
        return png.encode(p, "fast")

    def small(p: NDArray[np.uint8]) -> bytes:
        return png.encode(p, "small")

    coders: dict[str, Callable[[NDArray[np.uint8]], bytes]] = {
        "openimageio": oiio_png,
        "fast": fast,
        "small": small,
    }
    rows = []
    for name, pixels in _images().items():
        times: dict[str, list[float]] = {k: [] for k in coders}
        sizes = {k: len(fn(pixels)) for k, fn in coders.items()}
        for _ in range(repeat):
            for k, fn in coders.items():
                t0 = time.perf_counter()
                fn(pixels)
                times[k].append(time.perf_counter() - t0)
        med = {k: statistics.median(v) * 1e3 for k, v in times.items()}
        colours = len(np.unique(pixels.reshape(-1, 4).view(np.uint32)))
        rows.append(
            {
                "image": name,
                "colours": colours,
                "median_ms": med,
                "bytes": sizes,
                "speedup_fast": med["openimageio"] / med["fast"],
                "bytes_ratio_fast": sizes["fast"] / sizes["openimageio"],
            }
        )
    return {"benchmark": "encode", "rows": rows, "runs": repeat, **machine()}


def format_report(r: dict[str, Any]) -> str:
    lines = [
        f"toonlit bench encode ({r['processor']}, {r['cpus']} CPUs, Python {r['python']}; medians "
        f"of {r['runs']} interleaved runs)"
    ]
    for row in r["rows"]:
        m, b = row["median_ms"], row["bytes"]
        lines.append(
            f"  {row['image']:<14} ({row['colours']} colours): OpenImageIO {m['openimageio']:.2f} ms "
            f"{b['openimageio']} B; fast {m['fast']:.2f} ms {b['fast']} B "
            f"({row['speedup_fast']:.1f}x faster, {row['bytes_ratio_fast']:.2f}x the bytes); "
            f"small {m['small']:.2f} ms {b['small']} B"
        )
    lines.append("  goal: fast >= 4x faster than OpenImageIO at 512 and 2048, bytes <= 1.3x")
    return "\n".join(lines)
