"""Errors the renderer raises for bad input. Each names the field it is about (`loc`)."""

from __future__ import annotations


class SceneError(ValueError):
    """Input the renderer refuses; `loc` is the path of the field in the scene document."""

    def __init__(self, loc: tuple[str | int, ...], msg: str) -> None:
        super().__init__(f"{'.'.join(str(p) for p in loc)}: {msg}")
        self.loc = loc
        self.msg = msg


class MeshError(SceneError):
    """A mesh that cannot be loaded safely (bad glTF, external URI, unsupported primitive)."""

    def __init__(self, msg: str, loc: tuple[str | int, ...] = ("mesh",)) -> None:
        super().__init__(loc, msg)


class LimitError(SceneError):
    """Input over one of the service's size limits (vertices, triangles, pixels)."""
