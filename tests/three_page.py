"""A headless Chromium page with three.js r187 (tests/.three, as `make test` fetches it), served
from disk through Playwright routes, for the tests that have three.js draw what toonlit draws:
the viewer reference (test_viewer_reference.py) and the exported material (test_export.py).
The caller gives the page's script and the files it fetches; nothing reaches the network."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from tests.conftest import ROOT

THREE = ROOT / "tests" / ".three"
CHROMIUM = "/usr/bin/chromium"

HEAD = """<!doctype html><html><head><meta charset="utf-8">
<script type="importmap">{"imports": {"three": "/three/build/three.module.js",
  "three/addons/": "/three/jsm/"}}</script></head>
<body><canvas id="c"></canvas>
<script type="module">
import * as THREE from 'three';

// toonlit's camera (its view and projection matrices, row-major) as a three.js camera
function toonlitCamera(view, proj) {
  const cam = new THREE.Camera();
  cam.matrixAutoUpdate = false;
  const V = new THREE.Matrix4().fromArray(view).transpose();  // row-major in, column-major here
  cam.matrix.copy(V).invert();
  cam.matrixWorld.copy(cam.matrix);
  cam.matrixWorldInverse.copy(V);
  cam.projectionMatrix.fromArray(proj).transpose();
  cam.projectionMatrixInverse.copy(cam.projectionMatrix).invert();
  return cam;
}

// the scene drawn w x h by a fresh renderer on a transparent clear: {png (a data URL), error}
function snapshot(scene, cam, w, h, options = {}) {
  const canvas = document.getElementById('c');
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: false, alpha: true,
    preserveDrawingBuffer: true, ...options });
  renderer.setPixelRatio(1);
  renderer.setSize(w, h, false);
  renderer.setClearColor(0x000000, 0);
  renderer.render(scene, cam);
  const error = renderer.getContext().getError();
  const png = canvas.toDataURL('image/png');
  renderer.dispose();
  return { png, error };
}
"""
TAIL = """
window.ready = true;
</script></body></html>"""
TYPES = {
    ".js": "text/javascript",
    ".wasm": "application/wasm",
    ".glb": "model/gltf-binary",
    ".gltf": "model/gltf+json",
    ".png": "image/png",
    ".jpg": "image/jpeg",
}


def page_html(script: str) -> str:
    """A page whose module script is `script`, after THREE, toonlitCamera and snapshot."""
    return HEAD + script + TAIL


def missing() -> str | None:
    """What the page needs that this machine lacks, or None."""
    if not (THREE / "build" / "three.module.js").is_file():
        return "three.js in tests/.three (make test fetches it: python3 scripts/fetch_three.py)"
    if not Path(CHROMIUM).exists() and not shutil.which("chromium"):
        return f"Debian's Chromium at {CHROMIUM}"
    return None


def _type(path: str) -> str:
    return TYPES.get(Path(path).suffix, "application/octet-stream")


@contextmanager
def three_page(origin: str, html: str, files: dict[str, bytes]) -> Iterator[tuple[Any, list[str]]]:
    """(the page, its console errors), opened on `html` at `origin` once `window.ready`. Paths
    under /three/ are three.js's files; others are looked up in `files` (by path, which the
    caller may add to while the page is open); anything else is a 404."""
    from playwright.sync_api import sync_playwright

    def route(r: Any) -> None:
        path = r.request.url.removeprefix(origin)
        if path == "/":
            r.fulfill(status=200, content_type="text/html", body=html)
        elif path.startswith("/three/"):
            f = THREE / path.removeprefix("/three/")
            r.fulfill(status=200, content_type=_type(f.name), body=f.read_bytes())
        elif path in files:
            r.fulfill(status=200, content_type=_type(path), body=files[path])
        else:
            r.fulfill(status=404, body="")

    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=CHROMIUM,
            args=["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"],
        )
        page = browser.new_page()
        errors: list[str] = []
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.route(f"{origin}/**", route)
        page.goto(origin + "/")
        page.wait_for_function("window.ready === true", timeout=30_000)
        yield page, errors
        browser.close()
