"""A scene's look exported into an engine (renderer/export): the lights as the document gives
them, the files zipped with the warnings, for the HTTP route and the command line alike."""

from __future__ import annotations

import io
import json
import zipfile
from typing import Any

from renderer.export import TARGETS, LightSpec, export
from renderer.scene import Scene
from schemas import scene as doc
from schemas.boundary import light_input

ZIP_DATE = (2020, 1, 1, 0, 0, 0)  # fixed: the same scene gives the same bytes


def light_specs(document: doc.Scene) -> list[LightSpec]:
    """The document's lights with their attenuation registers resolved, in their own space."""
    out = []
    for i, light in enumerate(document.lights):
        got = light_input(i, light)
        out.append(
            LightSpec(
                got.kind,
                "world" if got.world else "view",
                got.position,
                got.direction,
                got.color,
                got.a,
                got.k,
            )
        )
    return out


def export_files(
    document: doc.Scene, scene: Scene, target: str
) -> tuple[dict[str, bytes], list[str]]:
    """The engine's files and the warnings (also in the zip as warnings.json)."""
    raw: dict[str, Any] = document.as_given()
    raw.get("mesh", {}).pop("glb", None)  # the model is the user's own: not copied in
    done = export(scene, target, light_specs(document), raw)
    files = dict(done.files)
    if done.warnings:
        files["warnings.json"] = json.dumps(done.warnings, indent=1).encode()
    return files, done.warnings


def zip_of(files: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name in sorted(files):
            z.writestr(zipfile.ZipInfo(name, ZIP_DATE), files[name])
    return buf.getvalue()


__all__ = ["TARGETS", "export_files", "light_specs", "zip_of"]
