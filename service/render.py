"""In-process rendering shared by the command line, the batch runner and the HTTP worker."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from renderer import gx
from renderer.gx.evaluate import dump
from renderer.mesh import MeshLimits
from renderer.scene import Scene as RenderScene
from schemas import scene as doc
from schemas.boundary import to_render_scene


@dataclass
class RenderResult:
    scene: RenderScene
    vertices: dict[str, Any] | None
    images: dict[str, bytes] = field(default_factory=dict)


def render_document(
    document: doc.Scene, *, base_dir: Path | None = None, limits: MeshLimits | None = None
) -> RenderResult:
    scene = to_render_scene(document, base_dir=base_dir, limits=limits)
    vertices = None
    if scene.outputs.vertices:
        result = gx.evaluate(scene, detail=scene.outputs.vertex_detail)
        vertices = dump(result, detail=scene.outputs.vertex_detail)
    return RenderResult(scene, vertices)


def write_outputs(result: RenderResult, out: Path) -> list[str]:
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, png in result.images.items():
        (out / f"{name}.png").write_bytes(png)
        written.append(f"{name}.png")
    if result.vertices is not None:
        (out / "vertices.json").write_text(json.dumps(result.vertices, separators=(",", ":")))
        written.append("vertices.json")
    return written
