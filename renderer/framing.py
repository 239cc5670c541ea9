"""Framing: the cameras of a request, fitted to the box they frame (api.md, "camera absent",
views and turntables). Plain inputs only (bounds, directions, a lens): the scene document's
fields are turned into these by schemas/cameras.py, once; renderer/assemble.py calls the fits.

Every fit takes the box (lo, hi) it frames rather than a mesh, so that one box can frame many
frames: `framing: "shared"` fits every frame of a request to the union of their boxes, and the
scale and ground line hold across a sprite sheet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from renderer.errors import SceneError
from renderer.scene import Camera

F64 = NDArray[np.float64]
Box = tuple[F64, F64]  # (lo, hi) corners
Placed = tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]
# how much room a fitted box keeps around it: 5% of the frame
MARGIN = 1.05


@dataclass(frozen=True)
class Lens:
    """A camera's lens: perspective with fov_y (degrees), or orthographic with ortho_height;
    `None` for a value the fit decides (near, far, the orthographic height)."""

    projection: str = "perspective"
    fov_y: float = 45.0
    ortho_height: float | None = None
    near: float | None = None
    far: float | None = None


def cross3(a: F64, b: F64) -> F64:
    """np.cross of two 3-vectors, the same products and differences in the same order
    (numpy's own cross, numeric.py) without its axis handling: a tenth of the time, which a
    request paid twice a camera."""
    if a.dtype != np.float64 or b.dtype != np.float64:
        return np.cross(a, b)  # other types' arithmetic is numpy's own
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def unit(v: F64) -> F64:
    """v / |v|, scale-safe (semantics.md section 4): where |v| overflows, v is first divided by
    its largest absolute component (others take the direct quotient, as they always did)."""
    with np.errstate(over="ignore"):
        n = np.linalg.norm(v)
    if not np.isfinite(n):
        v = v / np.max(np.abs(v))
        n = np.linalg.norm(v)
    out: F64 = v / n
    return out


def look_at(eye: F64, target: F64, up: F64) -> F64:
    f = unit(target - eye)
    # a huge but finite up (1e200) would overflow the cross product: only its direction counts
    if np.max(np.abs(up)) > 1e150:
        up = unit(up)
    s = unit(cross3(f, up))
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


def placed(eye: F64, target: F64, up: F64) -> Placed:
    """Eye, target and up as plain floats (what an answer reports)."""
    return (
        tuple(float(x) for x in eye),
        tuple(float(x) for x in target),
        tuple(float(x) for x in up),
    )


def union(boxes: list[Box]) -> Box:
    """The box around boxes."""
    lo = np.min(np.stack([b[0] for b in boxes]), axis=0)
    hi = np.max(np.stack([b[1] for b in boxes]), axis=0)
    return lo, hi


def sphere_fit(box: Box, fov_y_deg: float) -> tuple[F64, F64, float]:
    """Eye and target that fit the box's bounding sphere in fov_y, the eye on +z (api.md:
    camera absent), and the sphere's radius."""
    lo, hi = box
    center = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo) / 2) or 1.0
    dist = radius / math.sin(math.radians(fov_y_deg) / 2)
    return center + np.array([0.0, 0.0, dist]), center, radius


def toward_eye(azimuth: float, elevation: float) -> F64:
    """The unit vector from the target to the eye, in degrees about +y from +z towards +x and
    above the horizon."""
    az, el = math.radians(azimuth), math.radians(elevation)
    return np.array([math.sin(az) * math.cos(el), math.sin(el), math.cos(az) * math.cos(el)])


def hugging(dist: float, radius: float) -> tuple[float, float]:
    """Near and far planes that hug a bounding sphere seen from `dist`."""
    return max(dist - 2.0 * radius, dist * 1e-3), dist + 2.0 * radius


def default_camera(box: Box, aspect: float, fov_y: float = 45.0) -> Camera:
    """The camera of a scene without one: the box's centre targeted from +z at the distance
    that fits its bounding sphere; near and far hug the sphere."""
    eye, target, radius = sphere_fit(box, fov_y)
    dist = float(np.linalg.norm(eye - target))
    near, far = hugging(dist, radius)
    up = np.array([0.0, 1.0, 0.0])
    view = look_at(eye, target, up)
    return Camera(view, perspective(fov_y, aspect, near, far), placed(eye, target, up))


def framed_camera(box: Box, azimuth: float, elevation: float, lens: Lens, aspect: float) -> Camera:
    """The automatic camera from (azimuth, elevation), fitted to the box's corners (tighter
    than the bounding sphere of the camera-less default); the lens's given values kept."""
    az, el = math.radians(azimuth), math.radians(elevation)
    back = toward_eye(azimuth, elevation)
    if abs(el) > math.radians(89.9):
        # looking straight down or up: the screen's top is the far side (-z for top)
        s = 1.0 if el > 0 else -1.0
        up = np.array([-math.sin(az) * s, 0.0, -math.cos(az) * s])
    else:
        up = np.array([0.0, 1.0, 0.0])
    lo, hi = box
    center = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo) / 2) or 1.0
    basis = look_at(center + back, center, up)[:3, :3]  # rows: right, up, back
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    local = (corners - center) @ basis.T  # x right, y up, z towards the eye
    if lens.projection == "perspective":
        ty = math.tan(math.radians(lens.fov_y) / 2)
        tx = ty * aspect
        need = local[:, 2] + np.maximum(np.abs(local[:, 0]) / tx, np.abs(local[:, 1]) / ty) * MARGIN
        dist = max(float(need.max()), 1e-6)
        if dist <= radius * 1e-3:
            dist = radius / math.sin(math.radians(lens.fov_y) / 2)
    else:
        dist = 2.0 * radius + 1.0
    hug_near, hug_far = hugging(dist, radius)
    near = lens.near if lens.near is not None else hug_near
    far = lens.far if lens.far is not None else hug_far
    if near >= far:
        raise SceneError(("camera", "near"), f"near {near:g} must be less than far {far:g}")
    view = look_at(center + dist * back, center, up)
    where = placed(center + dist * back, center, up)
    if lens.projection == "perspective":
        return Camera(view, perspective(lens.fov_y, aspect, near, far), where)
    height = lens.ortho_height
    if height is None:
        extent = max(float(np.abs(local[:, 1]).max()), float(np.abs(local[:, 0]).max()) / aspect)
        height = 2.0 * extent * MARGIN or 2.0
    return Camera(view, orthographic(height, aspect, near, far), where)


def turntable_cameras(
    box: Box, frames: int, azimuth: float, elevation: float, lens: Lens, aspect: float
) -> list[Camera]:
    """Frames around the vertical axis through the box's centre, at the camera-less
    default's distance, from `azimuth` on in equal steps."""
    eye, center, radius = sphere_fit(box, lens.fov_y)
    if lens.projection == "perspective":
        dist = float(np.linalg.norm(eye - center))
    else:
        dist = 2.0 * radius + 1.0
    near, far = hugging(dist, radius)
    out = []
    for i in range(frames):
        back = toward_eye(azimuth + 360.0 * i / frames, elevation)
        up = np.array([0.0, 1.0, 0.0])
        view = look_at(center + dist * back, center, up)
        if lens.projection == "perspective":
            proj = perspective(lens.fov_y, aspect, near, far)
        else:
            height = lens.ortho_height if lens.ortho_height is not None else 2.2 * radius
            proj = orthographic(height, aspect, near, far)
        out.append(Camera(view, proj, placed(center + dist * back, center, up)))
    return out
