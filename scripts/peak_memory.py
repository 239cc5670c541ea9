"""The server's peak resident memory for the largest requests the default limits accept
(docs/service.md, Hostile input and memory): a real `toonlit serve` with the default settings,
each request after its peak is reset (/proc/PID/clear_refs), the peak read from VmHWM. Run: .venv/bin/python scripts/peak_memory.py"""

from __future__ import annotations

import base64
import json
import os
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from service.readiness import free_port, wait_ready  # noqa: E402
from tests import hostile_files as hostile  # noqa: E402
from tests.test_abuse import _post_glb  # noqa: E402


def status(pid: int, field: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) * 1024
    return 0


def post(url: str, scene: dict[str, Any]) -> int:
    req = urllib.request.Request(
        url + "/v1/render",
        data=json.dumps(scene).encode(),
        headers={"Content-Type": "application/json", "Accept": "application/zip"},
    )
    try:
        with urllib.request.urlopen(req, timeout=600) as r:
            r.read()
            return int(r.status)
    except urllib.error.HTTPError as e:
        return int(e.code)


def together(url: str, scene: dict[str, Any], n: int) -> str:
    """`n` copies of the request at once: their statuses (the process budget answers some
    with a 503 rather than let them pass the pod's memory together)."""
    import threading

    codes: list[int] = []
    threads = [threading.Thread(target=lambda: codes.append(post(url, scene))) for _ in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(600)
    return ",".join(map(str, sorted(codes)))


def stored_times(url: str, n: int) -> str:
    """A model uploaded once (POST /v1/models), then rendered at `n` distinct animation times:
    the store keeps one decoded mesh, counted whole (it kept one a time, uncounted)."""
    from service.bench.frames import walker_glb

    req = urllib.request.Request(
        url + "/v1/models", data=walker_glb(), headers={"Content-Type": "model/gltf-binary"}
    )
    with urllib.request.urlopen(req, timeout=60) as r:
        ident = json.loads(r.read())["id"]
    codes = {
        post(url, {"mesh": {"model": ident}, "image": {"width": 64, "height": 64},
                   "animation": {"time": k / n}})
        for k in range(n)
    }  # fmt: skip
    return ",".join(map(str, sorted(codes)))


def main() -> None:
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    exe = str(Path(sys.executable).parent / "toonlit")
    proc = subprocess.Popen(
        [exe, "serve", "--host", "127.0.0.1", "--port", str(port)], cwd=ROOT, env=os.environ
    )
    try:
        wait_ready(url, proc, timeout=60)
        post(url, {"mesh": {"builtin": "cube"}, "image": {"width": 8, "height": 8}})
        idle = status(proc.pid, "VmRSS")
        print(f"idle: {idle / 2**20:.0f} MiB")
        big = {
            "mesh": {"builtin": "sphere", "detail": 5},
            "image": {"width": 4096, "height": 4096},
            "accuracy": "reference",
            "lighting_rate": "pixel",
            "outputs": {
                "images": ["final", "color0", "alpha0", "color1", "alpha1", "texcoord0", "texel0"]
            },
        }
        fan = hostile.one_image_many_entries(16, 4096)
        fan_scene = {
            "image": {"width": 512, "height": 512},
            "textures": [{"material": "baseColor"}],
            "texgens": [{"source": "uv0"}],
        }
        hardware = {**big, "accuracy": "hardware", "lighting_rate": "vertex"}
        pose_scene = {"image": {"width": 64, "height": 64}, "animation": {"frames": 64}}
        fan_out_scene = {**fan_scene, "image": {"width": 64, "height": 64}}
        fan_out_scene["textures"] = [{"material": "baseColor"}] * 4
        small = {"mesh": {"builtin": "cube"}, "image": {"width": 4096, "height": 4096}}
        columns = {**small, "views": [{"azimuth": 0}, {"azimuth": 90}], "sheet": {"columns": 64}}
        outlined = {
            "mesh": {"builtin": "knot", "detail": 5},
            "image": {"width": 512, "height": 512},
            "outline": {"method": "screen", "width": 64, "crease_angle": 0.01},
        }
        three_views = {**small, "views": [{"azimuth": 120.0 * k} for k in range(3)]}
        cases = [
            ("4096x4096, hardware accuracy, every image (zip)", lambda: post(url, hardware)),
            ("4096x4096, reference at the pixel rate, every image (zip)", lambda: post(url, big)),
            ("16 image entries of one 4096x4096 WebP", lambda: _post_glb(url, fan, fan_scene, 600)),
            (
                "1,000 morph targets over 99,999 vertices (refused at the budget)",
                lambda: _post_glb(url, hostile.morph_targets_over_meshopt(99_999, 1000), {}, 600),
            ),
            # the third audit (issue 34)
            (
                "pose bomb: 1M vertices x 64 animation times (refused at the budget)",
                lambda: _post_glb(url, hostile.pose_bomb(1_000_000), pose_scene, 600),
            ),
            (
                "sampler fan-out: one 512 px translucent image x 108 OPAQUE samplers x 4 slots",
                lambda: _post_glb(url, hostile.sampler_fan_out(512), fan_out_scene, 600),
            ),
            ("one 4096 view with sheet.columns 64", lambda: post(url, columns)),
            ("four 3-view 4096x4096 zips at once", lambda: together(url, three_views, 4)),
            ("a stored model rendered at 100 animation times", lambda: stored_times(url, 100)),
            ("a screen outline marking every edge (width 64)", lambda: post(url, outlined)),
        ]
        for name, call in cases:
            time.sleep(2)  # an abandoned render before may still be drawing: let it end
            Path(f"/proc/{proc.pid}/clear_refs").write_text("5")
            before = status(proc.pid, "VmRSS")
            t0 = time.perf_counter()
            code = call()
            peak = status(proc.pid, "VmHWM")
            print(
                f"{name}: {code}, peak {peak / 2**20:.0f} MiB (+{(peak - before) / 2**20:.0f} "
                f"from {before / 2**20:.0f}), {time.perf_counter() - t0:.1f} s",
                flush=True,
            )
    finally:
        proc.terminate()
        proc.wait(30)


if __name__ == "__main__":
    main()
