"""Parsing a scene document and reporting what is wrong with it, field by field."""

from __future__ import annotations

import difflib
import typing
from typing import Any

from pydantic import BaseModel, ValidationError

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


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """The document models an annotation holds (inside lists, tuples, dicts and unions)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]


def fields_at(loc: list[str | int]) -> list[str]:
    """The field names that the object holding `loc`'s last part may have."""
    models: list[type[BaseModel]] = [Scene]
    for part in loc[:-1]:
        if isinstance(part, int):
            continue  # a list index: the same models
        models = [
            m
            for model in models
            if (field := model.model_fields.get(part)) is not None
            for m in _models_in(field.annotation)
        ]
    return sorted({f.alias or name for m in models for name, f in m.model_fields.items()})


def unknown_field_message(loc: list[str | int]) -> str:
    """`unknown field 'ligths': did you mean 'lights'?`, or the fields that exist there."""
    name = str(loc[-1])
    known = fields_at(loc)
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
    if close:
        return f"unknown field {name!r}: did you mean {close[0]!r}?"
    if known:
        return f"unknown field {name!r}; the fields here are {', '.join(known)}"
    return f"unknown field {name!r}"


def errors_of(exc: ValidationError) -> tuple[list[dict[str, Any]], bool]:
    errors = []
    malformed = False
    for e in exc.errors(include_url=False, include_input=False):
        if e["type"] in ("json_invalid", "json_type"):
            malformed = True
        loc = _clean_loc(tuple(e["loc"]))
        msg = unknown_field_message(loc) if e["type"] == "extra_forbidden" and loc else e["msg"]
        errors.append({"loc": loc, "msg": msg})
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
