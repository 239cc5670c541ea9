"""A real `toonlit serve` process on a loopback port, and `toonlit render --server` against it."""

from __future__ import annotations

import json
import os
import subprocess
import urllib.request
from pathlib import Path

import pytest

from tests.conftest import EXAMPLES, ROOT, TOONLIT, post_scene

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
    env = {**os.environ}
    local = subprocess.run(
        [EXE, "render", scene, "--out", str(tmp_path / "local")],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    remote = subprocess.run(
        [EXE, "render", scene, "--server", live_server, "--out", str(tmp_path / "remote")],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert local.returncode == 0, local.stderr
    assert remote.returncode == 0, remote.stderr
    names = sorted(p.name for p in (tmp_path / "local").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "remote").iterdir())
    assert "vertices.json" in names and "final.png" in names
    for n in names:
        assert (tmp_path / "local" / n).read_bytes() == (tmp_path / "remote" / n).read_bytes(), n


def test_render_through_the_server_reports_bad_input(live_server: str, tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"mesh": {"builtin": "cube"}, "image": {"width": 0}}))
    r = subprocess.run(
        [EXE, "render", str(bad), "--server", live_server, "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2
    assert "422" in r.stderr and "image.width" in r.stderr
