"""A real `toonlit serve` process on a loopback port, and `toonlit render --server` against it."""

from __future__ import annotations

import json
import os
import subprocess
import urllib.request
from pathlib import Path

import pytest

from tests.conftest import EXAMPLES, ROOT, TOONLIT, post_scene
from tests.helpers import toonlit

EXE = TOONLIT


def test_served_render_answers_png(live_server: str) -> None:
    scene = json.loads((ROOT / "service" / "demo" / "demo_scene.json").read_text())
    body, headers = post_scene(live_server, scene)
    assert headers["Content-Type"] == "image/png"
    assert "raster;dur=" in headers["Server-Timing"]
    assert body.startswith(b"\x89PNG")
    with urllib.request.urlopen(live_server + "/healthz", timeout=5) as r:
        assert json.loads(r.read()) == {"status": "ok"}
    with urllib.request.urlopen(live_server + "/metrics", timeout=5) as r:
        assert b'toonlit_requests_total{route="/v1/render",status="200"}' in r.read()


@pytest.mark.parametrize(
    "name", ["textured_duck", "ramp_row_by_register", "vertex_colours_png_ramp"]
)
def test_render_through_the_server_writes_the_same_files(
    live_server: str, name: str, tmp_path: Path
) -> None:
    scene = str(EXAMPLES / f"{name}.json")
    local = toonlit("render", scene, "--out", str(tmp_path / "local"))
    remote = toonlit("render", scene, "--server", live_server, "--out", str(tmp_path / "remote"))
    assert local.returncode == 0, local.stderr
    assert remote.returncode == 0, remote.stderr
    names = sorted(p.name for p in (tmp_path / "local").iterdir())
    stamp = tmp_path / "remote" / ".toonlit-render.json"
    assert names == sorted(p.name for p in (tmp_path / "remote").iterdir() if p != stamp)
    assert "vertices.json" in names and "final.png" in names
    for n in names:
        assert (tmp_path / "local" / n).read_bytes() == (tmp_path / "remote" / n).read_bytes(), n
    # the same render again: the stamp's ETag goes as If-None-Match, and the 304 keeps the files
    assert json.loads(stamp.read_text())["etag"].startswith('"')
    before = {n: (tmp_path / "remote" / n).stat().st_mtime_ns for n in names}
    again = toonlit("render", scene, "--server", live_server, "--out", str(tmp_path / "remote"))
    assert again.returncode == 0 and "not modified" in again.stdout, again.stderr
    assert before == {n: (tmp_path / "remote" / n).stat().st_mtime_ns for n in names}


def test_render_through_the_server_reports_bad_input(live_server: str, tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"mesh": {"builtin": "cube"}, "image": {"width": 0}}))
    r = toonlit("render", str(bad), "--server", live_server, "--out", str(tmp_path))
    assert r.returncode == 2
    assert "422" in r.stderr and "image.width" in r.stderr


def test_readiness_wait_gives_up_when_the_server_exits() -> None:
    """A server that dies while starting is reported at once, not after the whole timeout."""
    import sys
    import time

    from service.readiness import free_port, wait_ready

    proc = subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"])
    t0 = time.monotonic()
    assert wait_ready(f"http://127.0.0.1:{free_port()}", proc, timeout=30) is None
    assert proc.returncode == 3 and time.monotonic() - t0 < 10


def test_readiness_wait_returns_the_readyz_body(live_server: str) -> None:
    from service.readiness import wait_ready

    running = subprocess.Popen(["sleep", "30"])
    try:
        body = wait_ready(live_server, running, timeout=10)
    finally:
        running.kill()
        running.wait()
    assert body is not None and body["status"] == "ready" and body["gl_renderer"] and "jit" in body


def test_concurrent_requests_get_the_same_bytes_as_one_at_a_time(live_server: str) -> None:
    """Frames overlap in flight (draw on the GL thread, encode in the pool): each answer must
    still be exactly its own scene's image."""
    from concurrent.futures import ThreadPoolExecutor

    scenes = [
        json.loads((ROOT / "service" / "demo" / "demo_scene.json").read_text()),
        json.loads((EXAMPLES / "spot_presets.json").read_text()),
        json.loads((EXAMPLES / "eight_lights_knot.json").read_text()),
    ]
    for s in scenes:
        s["image"] = {**s.get("image", {}), "width": 128, "height": 128}
    alone = [post_scene(live_server, s)[0] for s in scenes]
    assert len(set(alone)) == len(scenes)  # three different images
    order = [k % len(scenes) for k in range(24)]
    with ThreadPoolExecutor(max_workers=8) as pool:
        answers = list(pool.map(lambda k: post_scene(live_server, scenes[k])[0], order))
    assert answers == [alone[k] for k in order]


@pytest.mark.parametrize(
    ("variable", "value", "says"),
    [
        ("TOONLIT_QUEUE_SIZE", "abc", "TOONLIT_QUEUE_SIZE='abc' is not a whole number"),
        ("TOONLIT_QUEUE_SIZE", "0", "TOONLIT_QUEUE_SIZE='0': Input should be greater than 0"),
        ("TOONLIT_UBERSHADER", "maybe", "TOONLIT_UBERSHADER='maybe' is not a yes/no value"),
        ("TOONLIT_JIT_OPTIMISE", "ture", "TOONLIT_JIT_OPTIMISE='ture' is not a yes/no value"),
    ],
)
def test_serve_refuses_a_bad_setting_naming_the_variable(
    variable: str, value: str, says: str
) -> None:
    proc = subprocess.run(
        [EXE, "serve", "--port", "0"],
        env={**os.environ, variable: value},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert says in proc.stderr
    assert "Traceback" not in proc.stderr


def _render_with(out: Path, **env: str) -> subprocess.CompletedProcess[str]:
    """`toonlit render` of the textured duck into `out`, with `env` added to the environment."""
    return subprocess.run(
        [EXE, "render", str(EXAMPLES / "textured_duck.json"), "--out", str(out)],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_render_refuses_a_bad_jit_switch_before_any_work(tmp_path: Path) -> None:
    proc = _render_with(tmp_path, TOONLIT_JIT_OPTIMISE="enabled")
    assert proc.returncode == 2
    assert "toonlit render: TOONLIT_JIT_OPTIMISE='enabled' is not a yes/no value" in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_render_names_the_egl_device_switch_when_it_picks_no_device(tmp_path: Path) -> None:
    """glcontext picks the EGL device by GLCONTEXT_DEVICE_INDEX (how a GPU that EGL does not
    list first is chosen): an index past the devices gets that fix, not the install advice."""
    proc = _render_with(tmp_path, GLCONTEXT_DEVICE_INDEX="99")
    assert proc.returncode == 3, proc.stderr
    assert "device index 99" in proc.stderr
    assert "GLCONTEXT_DEVICE_INDEX='99' picks the EGL device" in proc.stderr
    assert "apt-get" not in proc.stderr and "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_turntable_through_the_server_writes_its_frames(live_server: str, tmp_path: Path) -> None:
    scene = tmp_path / "turn.json"
    scene.write_text(
        json.dumps(
            {
                "mesh": {"builtin": "torus", "detail": 2},
                "image": {"width": 32, "height": 32},
                "turntable": {"frames": 3},
            }
        )
    )
    out = tmp_path / "out"
    r = toonlit("render", str(scene), "--server", live_server, "--out", str(out))
    assert r.returncode == 0, r.stderr
    for name in ("sprite_sheet.png", "animation.png", "frames.json", "frames/002/final.png"):
        assert (out / name).is_file(), name


def test_render_server_reads_nothing_outside_the_models_folder(
    live_server: str, tmp_path: Path
) -> None:
    """A .gltf whose buffer URIs name `../secret.txt` and an absolute path: refused before a
    byte is read or sent, as the in-process render refuses them."""
    import base64

    from tests.gltf_builder import TRI, Builder

    secret = tmp_path / "secret.txt"
    secret.write_bytes(b"\0" * 64)
    folder = tmp_path / "model"
    folder.mkdir()
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    good = b.gltf()
    blob = base64.b64decode(good["buffers"][0]["uri"].split(",", 1)[1])
    (folder / "tri.bin").write_bytes(blob)
    for name, uri in (("up", "../secret.txt"), ("abs", str(secret)), ("ok", "tri.bin")):
        doc = {**good, "buffers": [{"byteLength": len(blob), "uri": uri}]}
        (folder / f"{name}.gltf").write_text(json.dumps(doc))
        scene = folder / f"{name}.json"
        scene.write_text(
            json.dumps({"mesh": {"file": f"{name}.gltf"}, "image": {"width": 8, "height": 8}})
        )
        local = toonlit("render", str(scene), "--out", str(tmp_path / f"local-{name}"))
        remote = toonlit(
            "render", str(scene), "--server", live_server, "--out", str(tmp_path / name)
        )
        if name == "ok":
            assert local.returncode == 0 and remote.returncode == 0, remote.stderr
        else:
            assert local.returncode != 0 and remote.returncode == 2, (name, remote.stderr)
            assert "outside the model's folder" in remote.stderr or "refused" in remote.stderr
            assert not (tmp_path / name / "final.png").exists()
