"""Content negotiation and the answers' bytes: PNG, JSON (images as base64, the dump) or zip."""

from __future__ import annotations

import base64
import io
import json
import zipfile
from typing import Any

import numpy as np

from schemas import scene as doc
from service.frames import animation_png, bounds_of, sheet_json
from service.http.errors import Problem
from service.render import STAGES, RenderResult, json_bytes, sheet_and_frames, sheet_files

# image/apng: the frames of views or a turntable as an animated PNG (one frame: the PNG)
ANSWERS = ("image/png", "image/apng", "application/json", "application/zip")
ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # fixed member dates: same scene, same bytes


def choose_answer(accept: str | None) -> str:
    """The answer's media type from the Accept header; 406 when none is offered."""
    if not accept or not accept.strip():
        return "image/png"
    offers: list[tuple[float, int, str]] = []
    for order, part in enumerate(accept.split(",")):
        fields = [f.strip() for f in part.split(";")]
        media = fields[0].lower()
        q = 1.0
        for f in fields[1:]:
            if f.startswith("q="):
                try:
                    q = float(f[2:])
                except ValueError:
                    q = 0.0
        if q <= 0:
            continue
        if media in ("*/*", "image/*"):
            media = "image/png"
        elif media == "application/*":
            media = "application/json"
        if media in ANSWERS:
            offers.append((-q, order, media))
    if not offers:
        raise Problem(
            406,
            "Not acceptable",
            f"Accept {accept!r} offers none of {', '.join(ANSWERS)}",
            slug="not-acceptable",
        )
    return sorted(offers)[0][2]


def server_timing(timings: dict[str, float]) -> str:
    return ", ".join(f"{k};dur={timings.get(k, 0.0):.3f}" for k in STAGES)


def _npz(vertices: dict[str, Any]) -> bytes:
    """The dump's arrays in numpy's .npz format, written with fixed dates (deterministic)."""
    arrays: dict[str, np.ndarray] = {}
    for key in ("position_eye", "normal_eye", "color0", "alpha0", "color1", "alpha1"):
        arrays[key] = np.asarray(vertices[key])
    for k, st in enumerate(vertices["texcoords"]):
        arrays[f"texcoords_{k}"] = np.asarray(st, dtype=np.float64).reshape(-1, 2)
    for k, tx in zip(vertices["texel_texgens"], vertices["texels"], strict=True):
        arrays[f"texels_{k}"] = np.asarray(tx, dtype=np.int64).reshape(-1, 2)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, arr in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, arr, allow_pickle=False)
            z.writestr(zipfile.ZipInfo(f"{name}.npy", ZIP_DATE), member.getvalue())
    return buf.getvalue()


def _result_members(z: zipfile.ZipFile, result: RenderResult, prefix: str = "") -> None:
    """A render's images and dump (vertices.json, vertices.npz) under `prefix`."""
    for name, png in result.images.items():
        z.writestr(zipfile.ZipInfo(f"{prefix}{name}.png", ZIP_DATE), png)
    if result.vertices is not None:
        z.writestr(zipfile.ZipInfo(f"{prefix}vertices.json", ZIP_DATE), json_bytes(result.vertices))
        z.writestr(zipfile.ZipInfo(f"{prefix}vertices.npz", ZIP_DATE), _npz(result.vertices))


def _document_members(z: zipfile.ZipFile, document: doc.Scene, warnings: list[str]) -> None:
    """scene.json (the defaults filled in; a look's expansion as given) and, when there are
    any, warnings.json. Either posts again as an ordinary scene."""
    filled = document.as_given() if document.look is not None else document.filled()
    filled = without_uploaded_part(filled)
    z.writestr(zipfile.ZipInfo("scene.json", ZIP_DATE), json.dumps(filled, indent=1))
    if warnings:
        z.writestr(zipfile.ZipInfo("warnings.json", ZIP_DATE), json.dumps(warnings, indent=1))


def zip_answer(result: RenderResult, document: doc.Scene) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        _result_members(z, result)
        z.writestr(zipfile.ZipInfo("camera.json", ZIP_DATE), camera_json(result.scene))
        _document_members(z, document, list(result.scene.warnings))
    return buf.getvalue()


def camera_json(scene: Any) -> str:
    """camera.json of a single frame: the camera the render used and the box it framed, as
    the JSON answer reports them (the zip answer and `toonlit render` write it)."""
    return json.dumps({"camera": camera_used(scene), "bounds": bounds_of(scene)}, indent=1)


def answer_bytes(result: RenderResult, document: doc.Scene, answer: str) -> bytes:
    """The body of a render's answer in the media type the client accepted."""
    if answer in ("image/png", "image/apng"):
        return result.images["final"]
    if answer == "application/zip":
        return zip_answer(result, document)
    body = {
        "images": {k: base64.b64encode(v).decode() for k, v in result.images.items()},
        "vertices": result.vertices,
        "shader_key": result.shader_key,
        "timings_ms": result.timings_ms,
        "warnings": list(result.scene.warnings),
        "camera": camera_used(result.scene),
        "bounds": bounds_of(result.scene),
        **expansion(document),
    }
    return json_bytes(body)


def expansion(document: doc.Scene) -> dict[str, Any]:
    """A scene given by a look answers what it expanded to (`scene`), so that the artist can go
    from the look to the registers; other scenes are answered without it."""
    if document.look is None:
        return {}
    return {"scene": without_uploaded_part(document.as_given())}


def without_uploaded_part(scene: dict[str, Any]) -> dict[str, Any]:
    """The scene as it posts again beside the same mesh part: the uploaded model's place
    (`"glb": ""`, which the part filled) left out, with the mesh field when nothing else is in
    it (a scene holding it beside the part was refused as the mesh given twice)."""
    mesh = scene.get("mesh")
    if not isinstance(mesh, dict) or mesh.get("glb") != "":
        return scene
    rest = {k: v for k, v in mesh.items() if k != "glb"}
    out = {k: v for k, v in scene.items() if k != "mesh"}
    return {**out, "mesh": rest} if rest else out


def camera_used(scene: Any) -> dict[str, Any]:
    """The camera the render used: its view and projection matrices and, where it was placed
    (given or automatic), eye, target and up; a client orbits around these."""
    cam = scene.camera
    out: dict[str, Any] = {"view": cam.view.tolist(), "projection": cam.projection.tolist()}
    if cam.placed is not None:
        out.update(zip(("eye", "target", "up"), (list(v) for v in cam.placed), strict=True))
    return out


# ------------------------------------------------------------------------------ middleware


def total(results: list[RenderResult]) -> RenderResult:
    """One result for a request of several frames: the first frame's, with every stage's time
    summed over the frames."""
    first = results[0]
    timings = {k: round(sum(r.timings_ms.get(k, 0.0) for r in results), 3) for k in STAGES}
    return RenderResult(first.scene, None, {}, first.shader_key, timings)


def frames_answer(
    results: list[RenderResult], frames: list[Any], document: doc.Scene, answer: str
) -> bytes:
    """Several frames (views, turntable) as zip or JSON: zip holds frames/NNN/ (each frame's
    images and dump), sprite_sheet.png, animation.png and frames.json; JSON lists the frames
    and carries the sheet. (image/png and image/apng: service.render.image_answer.)"""
    sheets, meta, grid = sheet_and_frames(results, frames)
    warnings = list(results[0].scene.warnings)
    if answer == "application/zip":
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for i, r in enumerate(results):
                _result_members(z, r, f"frames/{i:03d}/")
            for name, data in sheets.items():
                z.writestr(zipfile.ZipInfo(name, ZIP_DATE), data)
            z.writestr(zipfile.ZipInfo("animation.png", ZIP_DATE), animation_png(frames))
            z.writestr(zipfile.ZipInfo("frames.json", ZIP_DATE), json.dumps(meta, indent=1))
            for name, data in sheet_files([r.scene for r in results], frames, grid).items():
                z.writestr(zipfile.ZipInfo(name, ZIP_DATE), data)
            _document_members(z, document, warnings)
        return buf.getvalue()
    body = {
        "frames": [
            {
                **frame_meta,
                "images": {k: base64.b64encode(v).decode() for k, v in r.images.items()},
                "vertices": r.vertices,
            }
            for frame_meta, r in zip(meta["frames"], results, strict=True)
        ],
        "grid": meta["grid"],
        "bounds": meta["bounds"],
        "sheet": sheet_json([r.scene for r in results], grid),
        "sprite_sheet": base64.b64encode(sheets["sprite_sheet.png"]).decode(),
        # every sheet image by name: the further pages and the maps (sheet.max_size, maps)
        **(
            {"sheets": {k: base64.b64encode(v).decode() for k, v in sheets.items()}}
            if len(sheets) > 1
            else {}
        ),
        "shader_key": results[0].shader_key,
        "timings_ms": total(results).timings_ms,
        "warnings": warnings,
        **expansion(document),
    }
    return json_bytes(body)
