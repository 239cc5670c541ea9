"""Errors the renderer raises for bad input. Each names the field it is about (`loc`)."""

from __future__ import annotations


class SceneError(ValueError):
    """Input the renderer refuses; `loc` is the path of the field in the scene document."""

    def __init__(self, loc: tuple[str | int, ...], msg: str) -> None:
        super().__init__(f"{'.'.join(str(p) for p in loc)}: {msg}")
        self.loc = loc
        self.msg = msg

    def __reduce__(self) -> tuple[object, ...]:
        # raised in a decoder's process (renderer.sandbox) and unpickled here: the message
        # alone would not rebuild it
        return (_rebuild, (type(self), self.loc, self.msg))


def _rebuild(cls: type[SceneError], loc: tuple[str | int, ...], msg: str) -> SceneError:
    e = cls.__new__(cls)
    SceneError.__init__(e, loc, msg)
    return e


class MeshError(SceneError):
    """A mesh that cannot be loaded safely (bad glTF, external URI, unsupported primitive)."""

    def __init__(self, msg: str, loc: tuple[str | int, ...] = ("mesh",)) -> None:
        super().__init__(loc, msg)


class LimitError(SceneError):
    """Input over one of the service's size limits (vertices, triangles, pixels)."""


class MemoryBusy(Exception):
    """The process's memory is held by work in flight: this request's charge does not fit
    beside it now, though alone it would (503 with Retry-After; renderer.budget)."""


class StorageFull(OSError):
    """The temporary folder (TOONLIT_TMPDIR) has no room for a decoder's file: the service's
    fault, not the request's (507)."""
