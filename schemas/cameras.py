"""Cameras for the renderer's scene from the document's fields: placed (eye, target, up), the
model's own (glTF), and the automatic ones, whose fits live in renderer/framing.py (the document's
lens becomes a framing.Lens here, once)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from renderer import framing
from renderer import mesh as meshes
from renderer.errors import SceneError
from renderer.framing import cross3, look_at, orthographic, perspective, placed
from renderer.scene import Camera
from schemas import scene as doc

F64 = NDArray[np.float64]


def ortho_height(c: doc.Camera, image_height: int) -> float | None:
    """The orthographic height given: ortho_height, or the image's height over
    pixels_per_unit; None where the fit decides."""
    if c.pixels_per_unit is not None:
        return image_height / c.pixels_per_unit
    return c.ortho_height if "ortho_height" in c.model_fields_set else None


def lens_of(c: doc.Camera, image_height: int) -> framing.Lens:
    """The document's lens fields as the fit reads them: values not given are the fit's."""
    given = c.model_fields_set
    return framing.Lens(
        projection=c.projection,
        fov_y=c.fov_y,
        ortho_height=ortho_height(c, image_height),
        near=c.near if "near" in given else None,
        far=c.far if "far" in given else None,
    )


def make_camera(
    c: doc.Camera | None,
    mesh: meshes.Mesh,
    width: int,
    height: int,
    warnings: list[str],
    box: framing.Box | None = None,
) -> Camera:
    """The document's camera; automatic ones fit `box` (default: the mesh's bounds)."""
    aspect = width / height
    box = mesh.bounds() if box is None else box
    if c is None:
        # api.md: target the bounding box centre, eye on +z at the distance that fits the
        # bounding sphere in fov_y; near and far hug the sphere.
        return framing.default_camera(box, aspect, doc.Camera().fov_y)
    if c.gltf is not None:
        return _file_camera(c.gltf, mesh, aspect, warnings)
    if c.framed:
        azimuth, elevation = c.direction()
        return framing.framed_camera(box, azimuth, elevation, lens_of(c, height), aspect)
    eye, target, up = np.array(c.eye), np.array(c.target), np.array(c.up)
    view = look_at(eye, target, up)
    if c.projection == "perspective":
        proj = perspective(c.fov_y, aspect, c.near, c.far)
    else:
        proj = orthographic(ortho_height(c, height) or c.ortho_height, aspect, c.near, c.far)
    return Camera(view, proj, placed(eye, target, up))


def _file_camera(index: int, mesh: meshes.Mesh, aspect: float, warnings: list[str]) -> Camera:
    """The glTF model's camera `index` at its node: it looks down its local -z with +y up
    (glTF 2.0 section 3.10); the image's own aspect wins over the file's aspectRatio."""
    if index >= len(mesh.cameras):
        raise SceneError(
            ("camera", "gltf"),
            f"the model has {len(mesh.cameras)} camera(s); there is no camera {index}",
        )
    cam = mesh.cameras[index]
    if cam is None:
        raise SceneError(("camera", "gltf"), f"no node of the model's scene places camera {index}")
    world = cam.world
    eye = world[:3, 3]
    forward = -world[:3, 2]
    up = world[:3, 1]
    if np.linalg.norm(forward) < 1e-12 or np.linalg.norm(np.cross(forward, up)) < 1e-12:
        raise SceneError(("camera", "gltf"), f"camera {index}'s node transform is degenerate")
    view = look_at(eye, eye + forward / np.linalg.norm(forward), up / np.linalg.norm(up))
    lo, hi = mesh.bounds()
    reach = float(np.linalg.norm((lo + hi) / 2 - eye) + np.linalg.norm(hi - lo))
    near = cam.znear if cam.znear > 0 else 1e-3 * max(reach, 1e-3)
    far = cam.zfar if cam.zfar is not None else max(reach * 2.0, near * 2.0)
    if far <= near:
        raise SceneError(("camera", "gltf"), f"camera {index} has zfar {far:g} <= znear {near:g}")
    if cam.projection == "perspective":
        if cam.aspect is not None and abs(cam.aspect - aspect) > 0.01 * aspect:
            warnings.append(
                f"camera {index} has aspectRatio {cam.aspect:g}; the image's {aspect:g} is used"
            )
        return Camera(view, perspective(math.degrees(cam.yfov), aspect, near, far))
    return Camera(view, orthographic(2.0 * cam.ymag, aspect, near, far))


def frame_cameras(
    document: doc.Scene, mesh: meshes.Mesh, box: framing.Box | None = None
) -> list[Camera] | None:
    """The cameras of a request with several frames (views, turntable), or None; automatic
    ones fit `box` (default: the mesh's bounds)."""
    img = document.image
    warnings: list[str] = []
    if document.views is not None:
        return [make_camera(v, mesh, img.width, img.height, warnings, box) for v in document.views]
    t = document.turntable
    if t is None:
        return None
    lens = lens_of(document.camera or doc.Camera(), img.height)
    return framing.turntable_cameras(
        mesh.bounds() if box is None else box,
        t.frames,
        t.azimuth,
        t.elevation,
        lens,
        img.width / img.height,
    )


__all__ = ["cross3", "frame_cameras", "lens_of", "look_at", "make_camera"]
