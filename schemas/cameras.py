"""The document's cameras as the renderer's inputs (renderer.assemble.CameraInput): placed (eye,
target, up), the model's own (glTF), and the automatic ones, whose fits live in
renderer/framing.py (the document's lens becomes a framing.Lens here, once)."""

from __future__ import annotations

from renderer import framing
from renderer.assemble import CameraInput, Turntable
from renderer.framing import cross3, look_at
from schemas import scene as doc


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


def camera_input(c: doc.Camera | None, image_height: int) -> CameraInput:
    """The camera a document field asks for (None: the automatic default camera)."""
    if c is None:
        return CameraInput("auto", framing.Lens(fov_y=doc.Camera().fov_y))
    if c.gltf is not None:
        return CameraInput("gltf", index=c.gltf)
    if c.framed:
        azimuth, elevation = c.direction()
        return CameraInput("framed", lens_of(c, image_height), azimuth=azimuth, elevation=elevation)
    lens = framing.Lens(
        projection=c.projection,
        fov_y=c.fov_y,
        ortho_height=ortho_height(c, image_height) or c.ortho_height,
    )
    e, t, u = c.eye, c.target, c.up
    return CameraInput(
        "placed",
        lens,
        eye=(e[0], e[1], e[2]),
        target=(t[0], t[1], t[2]),
        up=(u[0], u[1], u[2]),
        near=c.near,
        far=c.far,
    )


def direction_inputs(
    document: doc.Scene,
) -> tuple[tuple[CameraInput, ...] | None, Turntable | None]:
    """A request's directions: its views' cameras, or its turntable."""
    h = document.image.height
    views = None
    if document.views is not None:
        views = tuple(camera_input(v, h) for v in document.views)
    t = document.turntable
    turntable = None
    if t is not None:
        lens = lens_of(document.camera or doc.Camera(), h)
        turntable = Turntable(t.frames, t.azimuth, t.elevation, lens)
    return views, turntable


__all__ = ["camera_input", "cross3", "direction_inputs", "lens_of", "look_at"]
