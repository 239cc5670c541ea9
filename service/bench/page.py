"""`toonlit bench page`: a look tweak on a large model through the preview page's own request
path, before and after the page stored its model: each tweak posting the scene and the whole
.glb as multipart (as the page did), against storing the model once (POST /v1/models) and
posting the scene alone, naming it (mesh.model). In-process app (routing, validation, the GL
worker, encoding: all but the socket), no answer cache (every tweak is a new scene), the page's
request (every debug image and the dump), interleaved rounds."""

from __future__ import annotations

import json
import statistics
import time
from typing import Any

from service.bench.frames import _shared_model, walker_glb

# the page's request for one frame (service/static/client.js requestScene)
PAGE_OUTPUTS = {
    "images": ["final", "color0", "alpha0", "color1", "alpha1", "texcoord0", "texel0"],
    "vertices": True,
    "vertex_detail": False,
}
# with Diagnostics closed the page asks for the final image alone, with no dump
PAGE_OUTPUTS_CLOSED = {"images": ["final"], "vertices": False}
GOAL = 0.3  # issue 37: a tweak answers in <= 0.3x the time it took


def _models() -> dict[str, bytes]:
    out = {}
    truck = _shared_model("CesiumMilkTruck.glb")
    if truck is not None:
        out["CesiumMilkTruck.glb (2048x2048 texture)"] = truck
    walker = walker_glb(texture=1400)
    out[f"walker, 1400x1400 texture ({len(walker) / 1e6:.1f} MB)"] = walker
    return out


def run(repeat: int) -> dict[str, Any]:
    from fastapi.testclient import TestClient

    from service.bench.timing import machine
    from service.http.app import create_app
    from service.settings import Settings

    rows = []
    settings = Settings(answer_cache_bytes=0)
    with TestClient(create_app(settings), base_url="http://localhost") as client:
        info = client.get("/readyz").json()
        for name, glb in _models().items():
            stored = client.post(
                "/v1/models", content=glb, headers={"Content-Type": "model/gltf-binary"}
            )
            assert stored.status_code == 201, stored.text
            ident = stored.json()["id"]
            tweak = 0

            def scene(outputs: dict[str, Any] = PAGE_OUTPUTS) -> dict[str, Any]:
                nonlocal tweak
                tweak += 1  # each tweak a new ambient: a new scene, as an artist's drag makes
                return {
                    "look": {"kind": "cel", "ambient": tweak % 200},
                    "camera": {"view": "three_quarter"},
                    "image": {"width": 512, "height": 512, "cull": "material"},
                    "outputs": outputs,
                }

            def multipart(glb: bytes = glb) -> None:
                r = client.post(
                    "/v1/render",
                    data={"scene": json.dumps(scene())},
                    files={"mesh": ("model.glb", glb, "model/gltf-binary")},
                    headers={"Accept": "application/json"},
                )
                assert r.status_code == 200, r.text

            def by_id(outputs: dict[str, Any] = PAGE_OUTPUTS, ident: str = ident) -> None:
                r = client.post(
                    "/v1/render",
                    json={**scene(outputs), "mesh": {"model": ident}},
                    headers={"Accept": "application/json"},
                )
                assert r.status_code == 200, r.text

            def closed() -> None:
                by_id(PAGE_OUTPUTS_CLOSED)

            multipart()
            by_id()  # warm: programs compiled, the stored model decoded
            closed()
            before: list[float] = []
            after: list[float] = []
            final_only: list[float] = []
            for _ in range(repeat):
                for fn, acc in ((multipart, before), (by_id, after), (closed, final_only)):
                    t0 = time.perf_counter()
                    fn()
                    acc.append(time.perf_counter() - t0)
            b, a = statistics.median(before) * 1e3, statistics.median(after) * 1e3
            c = statistics.median(final_only) * 1e3
            rows.append(
                {
                    "model": name,
                    "bytes": len(glb),
                    "multipart_ms": b,
                    "stored_ms": a,
                    "ratio": a / b,
                    "stored_final_only_ms": c,
                    "final_only_ratio": c / b,
                }
            )
    return {
        "benchmark": "page",
        "rows": rows,
        "goal_ratio": GOAL,
        "runs": repeat,
        "gl_renderer": info.get("gl_renderer", "?"),
        **machine(),
    }


def format_report(r: dict[str, Any]) -> str:
    lines = [
        f"toonlit bench page ({r['gl_renderer']}; {r['machine']}, {r['cpus']} CPUs)",
        f"  a look tweak through the page's request (512x512, every debug image and the dump), "
        f"median of {r['runs']} interleaved runs: the .glb sent each time against stored once",
    ]
    for row in r["rows"]:
        lines.append(
            f"  {row['model']:<42} {row['multipart_ms']:8.1f} ms -> {row['stored_ms']:7.1f} ms  "
            f"{row['ratio']:.3f}x; Diagnostics closed (the final image alone) "
            f"{row['stored_final_only_ms']:.1f} ms {row['final_only_ratio']:.3f}x "
            f"(goal <= {r['goal_ratio']}x)"
        )
    return "\n".join(lines)
