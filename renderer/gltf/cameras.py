"""The model's own cameras (glTF 2.0 section 3.10), placed at their nodes."""

from __future__ import annotations

import math
from typing import Any

from renderer.errors import MeshError
from renderer.gltf.container import Gltf, as_object
from renderer.mesh import F64, FileCamera


def file_camera(g: Gltf, index: Any, world: F64) -> FileCamera:
    cam = g.item("cameras", index)
    loc = g.loc("cameras", index)
    kind = cam.get("type")
    if kind not in ("perspective", "orthographic"):
        raise MeshError(f"type must be perspective or orthographic, not {kind!r}", (*loc, "type"))
    params = as_object(cam.get(kind, {}), (*loc, kind))

    def number(name: str, default: float | None, positive: bool = True) -> float | None:
        v = params.get(name, default)
        if v is None:
            return None
        if (
            isinstance(v, bool)
            or not isinstance(v, (int, float))
            or not math.isfinite(v)
            or (positive and v <= 0)
        ):
            raise MeshError("must be a positive finite number", (*loc, kind, name))
        return float(v)

    name = cam.get("name") if isinstance(cam.get("name"), str) else None
    if kind == "perspective":
        yfov = number("yfov", None)
        if yfov is None or yfov >= math.pi:
            raise MeshError("yfov must be given, below pi radians", (*loc, kind, "yfov"))
        return FileCamera(
            world,
            kind,
            yfov=yfov,
            aspect=number("aspectRatio", None),
            znear=number("znear", 0.01) or 0.01,
            zfar=number("zfar", None),
            name=name,
        )
    ymag = number("ymag", 1.0) or 1.0
    return FileCamera(
        world,
        kind,
        znear=number("znear", 0.01, positive=False) or 0.0,
        zfar=number("zfar", 100.0),
        ymag=abs(ymag),
        name=name,
    )
