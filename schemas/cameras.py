"""Cameras for the renderer's scene: placed (eye, target, up), the model's own (glTF), the
automatic one framing the mesh from any side, and the frames of views and turntables."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from renderer import load
from renderer import mesh as meshes
from renderer.errors import SceneError
from renderer.scene import (
    Camera,
)
from schemas import scene as doc

F64 = NDArray[np.float64]


def cross3(a: F64, b: F64) -> F64:
    """np.cross of two 3-vectors, the same products and differences in the same order
    (numpy's own cross, numeric.py) without its axis handling: a tenth of the time, which a
    request paid twice a camera."""
    if a.dtype != np.float64 or b.dtype != np.float64:
        return np.cross(a, b)  # other types' arithmetic is numpy's own
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def look_at(eye: F64, target: F64, up: F64) -> F64:
    f = target - eye
    f = f / np.linalg.norm(f)
    s = cross3(f, up)
    s = s / np.linalg.norm(s)
    u = cross3(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_y_deg: float, aspect: float, near: float, far: float) -> F64:
    f = 1.0 / math.tan(math.radians(fov_y_deg) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = f / aspect, f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def orthographic(height: float, aspect: float, near: float, far: float) -> F64:
    m = np.eye(4)
    m[0, 0] = 2.0 / (height * aspect)
    m[1, 1] = 2.0 / height
    m[2, 2] = -2.0 / (far - near)
    m[2, 3] = -(far + near) / (far - near)
    return m


Placed = tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]


def _placed(eye: F64, target: F64, up: F64) -> Placed:
    """Eye, target and up as plain floats (what an answer reports)."""
    return (
        tuple(float(x) for x in eye),
        tuple(float(x) for x in target),
        tuple(float(x) for x in up),
    )


def make_camera(
    c: doc.Camera | None, mesh: meshes.Mesh, width: int, height: int, warnings: list[str]
) -> Camera:
    aspect = width / height
    if c is None:
        # api.md: target the bounding box centre, eye on +z at the distance that fits the
        # bounding sphere in fov_y; near and far hug the sphere.
        c0 = doc.Camera()
        eye, target, radius = load.frame(mesh, c0.fov_y)
        dist = float(np.linalg.norm(eye - target))
        near, far = _hugging(dist, radius)
        up = np.array([0.0, 1.0, 0.0])
        view = look_at(eye, target, up)
        return Camera(view, perspective(c0.fov_y, aspect, near, far), _placed(eye, target, up))
    if c.gltf is not None:
        return _file_camera(c.gltf, mesh, aspect, warnings)
    if c.framed:
        return _framed_camera(c, mesh, aspect)
    eye, target, up = np.array(c.eye), np.array(c.target), np.array(c.up)
    view = look_at(eye, target, up)
    if c.projection == "perspective":
        proj = perspective(c.fov_y, aspect, c.near, c.far)
    else:
        proj = orthographic(c.ortho_height, aspect, c.near, c.far)
    return Camera(view, proj, _placed(eye, target, up))


def _toward_eye(azimuth: float, elevation: float) -> F64:
    """The unit vector from the target to the eye, in degrees about +y from +z towards +x and
    above the horizon."""
    az, el = math.radians(azimuth), math.radians(elevation)
    return np.array([math.sin(az) * math.cos(el), math.sin(el), math.cos(az) * math.cos(el)])


def _hugging(dist: float, radius: float) -> tuple[float, float]:
    """Near and far planes that hug a bounding sphere seen from `dist`."""
    return max(dist - 2.0 * radius, dist * 1e-3), dist + 2.0 * radius


def _framed_camera(c: doc.Camera, mesh: meshes.Mesh, aspect: float) -> Camera:
    """The automatic camera from (azimuth, elevation), fitted to the bounding box's corners
    (tighter than the bounding sphere of the camera-less default); lens fields as given."""
    azimuth, elevation = c.direction()
    az, el = math.radians(azimuth), math.radians(elevation)
    back = _toward_eye(azimuth, elevation)
    if abs(el) > math.radians(89.9):
        # looking straight down or up: the screen's top is the far side (-z for top)
        s = 1.0 if el > 0 else -1.0
        up = np.array([-math.sin(az) * s, 0.0, -math.cos(az) * s])
    else:
        up = np.array([0.0, 1.0, 0.0])
    lo, hi = mesh.bounds()
    center = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo) / 2) or 1.0
    basis = look_at(center + back, center, up)[:3, :3]  # rows: right, up, back
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    local = (corners - center) @ basis.T  # x right, y up, z towards the eye
    margin = 1.05
    given = c.model_fields_set
    if c.projection == "perspective":
        ty = math.tan(math.radians(c.fov_y) / 2)
        tx = ty * aspect
        need = local[:, 2] + np.maximum(np.abs(local[:, 0]) / tx, np.abs(local[:, 1]) / ty) * margin
        dist = max(float(need.max()), 1e-6)
        if dist <= radius * 1e-3:
            dist = radius / math.sin(math.radians(c.fov_y) / 2)
    else:
        dist = 2.0 * radius + 1.0
    hug_near, hug_far = _hugging(dist, radius)
    near = c.near if "near" in given else hug_near
    far = c.far if "far" in given else hug_far
    if near >= far:
        raise SceneError(("camera", "near"), f"near {near:g} must be less than far {far:g}")
    view = look_at(center + dist * back, center, up)
    placed = _placed(center + dist * back, center, up)
    if c.projection == "perspective":
        return Camera(view, perspective(c.fov_y, aspect, near, far), placed)
    height = c.ortho_height
    if "ortho_height" not in given:
        extent = max(float(np.abs(local[:, 1]).max()), float(np.abs(local[:, 0]).max()) / aspect)
        height = 2.0 * extent * margin or 2.0
    return Camera(view, orthographic(height, aspect, near, far), placed)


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


def frame_cameras(document: doc.Scene, mesh: meshes.Mesh) -> list[Camera] | None:
    """The cameras of a request with several frames (views, turntable), or None."""
    img = document.image
    warnings: list[str] = []
    if document.views is not None:
        return [make_camera(v, mesh, img.width, img.height, warnings) for v in document.views]
    t = document.turntable
    if t is None:
        return None
    lens = document.camera or doc.Camera()
    aspect = img.width / img.height
    eye, center, radius = load.frame(mesh, lens.fov_y)  # the camera-less default's fit
    if lens.projection == "perspective":
        dist = float(np.linalg.norm(eye - center))
    else:
        dist = 2.0 * radius + 1.0
    near, far = _hugging(dist, radius)
    out = []
    for i in range(t.frames):
        back = _toward_eye(t.azimuth + 360.0 * i / t.frames, t.elevation)
        up = np.array([0.0, 1.0, 0.0])
        view = look_at(center + dist * back, center, up)
        if lens.projection == "perspective":
            proj = perspective(lens.fov_y, aspect, near, far)
        else:
            height = lens.ortho_height if "ortho_height" in lens.model_fields_set else 2.2 * radius
            proj = orthographic(height, aspect, near, far)
        out.append(Camera(view, proj, _placed(center + dist * back, center, up)))
    return out
