"""Parsing a scene document and reporting what is wrong with it, field by field."""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError

from renderer.errors import SceneError
from schemas.scene import Scene


class SceneInvalid(Exception):
    """A scene document that failed validation; `errors` name each offending field."""

    def __init__(self, errors: list[dict[str, Any]], malformed: bool = False) -> None:
        self.errors = errors
        self.malformed = malformed  # not JSON at all (400) rather than an invalid scene (422)
        super().__init__(
            "; ".join(f"{'.'.join(map(str, e['loc'])) or '(document)'}: {e['msg']}" for e in errors)
        )


def _clean_loc(loc: tuple[Any, ...]) -> list[str | int]:
    # pydantic adds the name of a function validator to some locations; drop what is no field.
    return [p for p in loc if isinstance(p, int) or not str(p).startswith("function-")]


def errors_of(exc: ValidationError) -> tuple[list[dict[str, Any]], bool]:
    errors = []
    malformed = False
    for e in exc.errors(include_url=False, include_input=False):
        if e["type"] in ("json_invalid", "json_type"):
            malformed = True
        errors.append({"loc": _clean_loc(tuple(e["loc"])), "msg": e["msg"]})
    return errors, malformed


def parse_scene(data: bytes | str | dict[str, Any], *, allow_file: bool = False) -> Scene:
    """Validate a scene document given as JSON text or as an already-parsed object."""
    context = {"allow_file": allow_file}
    try:
        if isinstance(data, dict):
            return Scene.model_validate(data, context=context)
        return Scene.model_validate_json(data, context=context)
    except ValidationError as exc:
        errors, malformed = errors_of(exc)
        raise SceneInvalid(errors, malformed) from None


def scene_error(exc: SceneError) -> SceneInvalid:
    return SceneInvalid([{"loc": list(exc.loc), "msg": exc.msg}])
