"""Small builders shared by the tests: one-vertex scenes with an identity view, the
`toonlit` command line as a subprocess, and a small scene posted to a test client."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from renderer import gx
from renderer.gx.evaluate import VertexResult
from renderer.scene import Scene
from schemas.boundary import to_render_scene
from schemas.parse import parse_scene

# eye at the origin looking down -z with +y up: the view matrix is the identity
IDENTITY_CAMERA = {"eye": [0.0, 0.0, 0.0], "target": [0.0, 0.0, -1.0], "up": [0.0, 1.0, 0.0]}


def triangle_at(p: list[float], n: list[float]) -> dict[str, Any]:
    """A tiny triangle whose first vertex is at p with normal n (all three share n)."""
    q = [p, [p[0] + 1e-3, p[1], p[2]], [p[0], p[1] + 1e-3, p[2]]]
    return {"arrays": {"positions": q, "normals": [n, n, n]}}


def scene(doc: dict[str, Any]) -> Scene:
    doc = {"camera": IDENTITY_CAMERA, **doc}
    return to_render_scene(parse_scene(doc))


def vertex0(doc: dict[str, Any], detail: bool = True) -> VertexResult:
    return gx.evaluate(scene(doc), detail=detail)


def view_light(**kw: Any) -> dict[str, Any]:
    return {"space": "view", **kw}


def lit(channel: str = "color0", **kw: Any) -> dict[str, Any]:
    return {channel: {"lighting": True, **kw}}


def first(arr: np.ndarray) -> Any:
    return arr[0].tolist()


def toonlit(*args: str) -> subprocess.CompletedProcess[str]:
    """The real console script, run from the repository root."""
    exe = Path(sys.executable).parent / "toonlit"
    return subprocess.run(
        [str(exe), *args],
        capture_output=True,
        text=True,
        cwd=Path(__file__).resolve().parent.parent,
        timeout=300,
        env={**os.environ, "PYTHONHASHSEED": "0"},
    )


# a small scene the service tests post
SMALL: dict[str, Any] = {
    "mesh": {"builtin": "sphere", "detail": 2},
    "image": {"width": 64, "height": 64},
    "lights": [{"kind": "point", "position": [1.0, 2.0, 3.0]}],
    "channels": {"color1": {"lighting": True, "diffuse": "clamp", "attenuation": "none"}},
    "texgens": [{"source": "color1"}],
    "textures": [{"rows": [[[20, 30, 90, 255], [90, 130, 200, 255], [240, 240, 255, 255]]]}],
    "stages": [{"preset": "replace"}],
}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def post(client: Any, body: Any, accept: str | None = None, **kw: Any) -> Any:
    headers = {"Content-Type": "application/json", **({"Accept": accept} if accept else {})}
    data = body if isinstance(body, bytes | str) else json.dumps(body)
    return client.post(
        "/v1/render", content=data, headers={**headers, **kw.pop("headers", {})}, **kw
    )
