"""`toonlit render --server URL`: the same files as in-process, rendered by a running service."""

from __future__ import annotations

import base64
import io
import json
import sys
import urllib.error
import urllib.request
import uuid
import zipfile
from pathlib import Path
from typing import Any


def _inline_gltf(path: Path) -> dict[str, Any]:
    """A .gltf with its relative buffers and images embedded as data: URIs."""
    doc: dict[str, Any] = json.loads(path.read_text())
    for kind in ("buffers", "images"):
        for item in doc.get(kind, []):
            uri = item.get("uri")
            if isinstance(uri, str) and not uri.startswith("data:"):
                data = (path.parent / uri).read_bytes()
                item["uri"] = (
                    "data:application/octet-stream;base64," + base64.b64encode(data).decode()
                )
    return doc


def _request(url: str, scene: dict[str, Any], glb: bytes | None) -> urllib.request.Request:
    headers = {"Accept": "application/zip"}
    if glb is None:
        body = json.dumps(scene).encode()
        headers["Content-Type"] = "application/json"
    else:
        boundary = uuid.uuid4().hex
        parts = [
            f'--{boundary}\r\nContent-Disposition: form-data; name="scene"\r\n'
            f"Content-Type: application/json\r\n\r\n".encode()
            + json.dumps(scene).encode()
            + b"\r\n",
            f'--{boundary}\r\nContent-Disposition: form-data; name="mesh"; filename="mesh.glb"\r\n'
            f"Content-Type: model/gltf-binary\r\n\r\n".encode()
            + glb
            + b"\r\n",
            f"--{boundary}--\r\n".encode(),
        ]
        body = b"".join(parts)
        headers["Content-Type"] = f"multipart/form-data; boundary={boundary}"
    return urllib.request.Request(
        url.rstrip("/") + "/v1/render", data=body, headers=headers, method="POST"
    )


def render_remote(url: str, scene_path: Path, out: Path, timeout: float = 300.0) -> int:
    try:
        scene = json.loads(scene_path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        print(f"toonlit: cannot read {scene_path}: {e}", file=sys.stderr)
        return 2
    glb = None
    mesh = scene.get("mesh") if isinstance(scene, dict) else None
    if isinstance(mesh, dict) and isinstance(mesh.get("file"), str):
        model = Path(mesh["file"])
        model = model if model.is_absolute() else scene_path.parent / model
        try:
            if model.suffix.lower() == ".glb":
                glb = model.read_bytes()
                scene = {k: v for k, v in scene.items() if k != "mesh"}
            else:
                scene = {**scene, "mesh": {"gltf": _inline_gltf(model)}}
        except OSError as e:
            print(f"toonlit: cannot read the mesh {model}: {e.strerror}", file=sys.stderr)
            return 2
    try:
        with urllib.request.urlopen(_request(url, scene, glb), timeout=timeout) as resp:
            data = resp.read()
    except urllib.error.HTTPError as e:
        try:
            problem = json.loads(e.read())
        except ValueError:
            problem = {"title": e.reason, "detail": ""}
        print(
            f"toonlit: {scene_path}: {e.code} {problem.get('title')}: {problem.get('detail')}",
            file=sys.stderr,
        )
        for err in problem.get("errors", []) or []:
            print(f"  {'.'.join(map(str, err['loc']))}: {err['msg']}", file=sys.stderr)
        return 2 if 400 <= e.code < 500 else 1
    except urllib.error.URLError as e:
        print(f"toonlit: cannot reach {url}: {e.reason}", file=sys.stderr)
        return 1
    out.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        for name in z.namelist():
            if name.endswith(".png") or name == "vertices.json":
                (out / name).write_bytes(z.read(name))
                print(out / name)
    return 0
