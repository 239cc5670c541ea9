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

from renderer.errors import SceneError


def _inline_gltf(path: Path) -> dict[str, Any]:
    """A .gltf with its relative buffers and images embedded as data: URIs, read with the
    in-process render's confinement (renderer.load.folder_resolver): nothing outside the
    model's folder is read, let alone sent (`../secret.txt` and `/etc/hostname` were)."""
    from renderer.load import folder_resolver

    read = folder_resolver(path.parent)
    doc: dict[str, Any] = json.loads(path.read_text())
    for kind in ("buffers", "images"):
        for item in doc.get(kind, []):
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and not uri.startswith("data:"):
                data = read(uri)
                item["uri"] = (
                    "data:application/octet-stream;base64," + base64.b64encode(data).decode()
                )
    return doc


# beside a --server render's files: the answer's ETag and the files it wrote, so that the same
# render again is a 304 (If-None-Match) that leaves them as they are
STAMP = ".toonlit-render.json"


def _held_tag(out: Path) -> str | None:
    """The ETag of the render `out` holds, if every file it wrote is still there."""
    try:
        stamp = json.loads((out / STAMP).read_text())
        tag, files = stamp["etag"], stamp["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not isinstance(tag, str) or not all((out / f).is_file() for f in files):
        return None
    return tag


def _request(
    url: str, scene: dict[str, Any], glb: bytes | None, tag: str | None = None
) -> urllib.request.Request:
    headers = {"Accept": "application/zip"}
    if tag is not None:
        headers["If-None-Match"] = tag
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
        except (SceneError, ValueError) as e:
            print(f"toonlit: {model}: {e}", file=sys.stderr)
            return 2
    held = _held_tag(out)
    try:
        with urllib.request.urlopen(_request(url, scene, glb, held), timeout=timeout) as resp:
            data = resp.read()
            tag = resp.headers.get("ETag")
    except urllib.error.HTTPError as e:
        if e.code == 304:
            print(f"{out}: not modified (it holds this render)")
            return 0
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
    (out / STAMP).unlink(missing_ok=True)
    written = []
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        for name in z.namelist():
            parts = Path(name).parts
            unsafe = Path(name).is_absolute() or ".." in parts
            if unsafe or not (
                name.endswith(".png")
                or parts[-1] in ("vertices.json", "frames.json", "sheet.json", "camera.json")
            ):
                continue  # the scene and warnings stay in the zip; no path leaves `out`
            target = out / name
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(z.read(name))
            written.append(name)
            print(target)
    if tag:
        (out / STAMP).write_text(json.dumps({"etag": tag, "files": written}))
    return 0
