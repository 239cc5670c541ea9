"""The batch's inputs: scenes discovered in a folder or a JSON-lines manifest, each a Task, and
the hash that decides whether a finished scene can be skipped."""

from __future__ import annotations

import hashlib
import json
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from schemas.parse import SceneInvalid, parse_scene


@dataclass(frozen=True)
class Task:
    id: str
    source: str  # where the scene came from: a file, or manifest:line
    text: str  # the scene JSON
    base_dir: str  # resolves mesh.file
    root: str = ""  # every file the scene reads lies inside (resolved); "" for none
    error: str | None = None  # why the input cannot be a scene: the task fails with it
    digest: str = ""  # scene_hash, once the batch has computed it to skip finished scenes
    attempts: int = 1  # the runs that have started this scene, this one included


def _read_json(path: Path) -> Any:
    return json.loads(path.read_text())


def outside(path: Path, root: Path) -> bool:
    """`path` (symlinks resolved) does not lie inside `root`."""
    try:
        return not path.resolve().is_relative_to(root.resolve())
    except (OSError, RuntimeError):  # a symlink loop
        return True


def _confined(name: str, path: Path, root: Path) -> str | None:
    """The refusal of a path outside the batch root, in the same words whether or not the
    file exists (so that it tells nothing about the rest of the machine)."""
    if outside(path, root):
        return f"{name} {str(path)!r} is outside the batch root {str(root)!r} (see --root)"
    return None


# a scene file larger than this is refused unread (the service's body limit is 32 MiB): a huge
# one aborted the whole batch with MemoryError
MAX_SCENE_BYTES = 64 << 20


def _text(path: Path) -> tuple[str, str | None]:
    """A scene file's text, or why it cannot be read (not a regular file, too large, not
    UTF-8, unreadable). A FIFO among the scenes hung the batch forever: only regular files
    are opened."""
    try:
        info = path.stat()
        if not stat.S_ISREG(info.st_mode):
            return "", f"{path.name} is not a regular file"
        if info.st_size > MAX_SCENE_BYTES:
            return (
                "",
                f"{path.name} is {info.st_size:,} bytes; scenes are at most {MAX_SCENE_BYTES:,}",
            )
        return path.read_bytes().decode("utf-8"), None
    except MemoryError:
        return "", f"{path.name} is too large to read here"
    except UnicodeDecodeError as e:
        return "", f"{path.name} is not UTF-8 text (byte {e.start}: {e.reason})"
    except OSError as e:
        return "", f"{path.name} cannot be read: {e.strerror}"


def discover(source: Path, root: Path | None = None, exclude: Path | None = None) -> list[Task]:
    """Scenes from a directory of *.json files (recursively, sorted) or a JSON-lines manifest
    whose lines are scene objects or scene paths (relative to the manifest). Every file a scene
    names lies inside `root` (default: the directory, or the manifest's folder); files inside
    `exclude` (the run's output folder) are never taken for scenes. An input that cannot be a
    scene (not UTF-8, not JSON, outside the root) becomes a task that fails with the reason."""
    tasks: list[Task] = []
    if source.is_dir():
        top = (root or source).resolve()
        for path in sorted(source.rglob("*.json")):
            if exclude is not None and not outside(path, exclude):
                continue  # the run's own records, dumps and manifests
            rel = path.relative_to(source).with_suffix("")
            tid = rel.as_posix().replace("/", "__")
            refusal = _confined("the scene", path, top)
            text, error = ("", refusal) if refusal else _text(path)
            tasks.append(Task(tid, str(path), text, str(path.parent), str(top), error))
        return tasks
    top = (root or source.parent).resolve()
    # decoded line by line, so that one line that is not UTF-8 fails alone
    for n, data in enumerate(source.read_bytes().split(b"\n"), start=1):
        try:
            line = data.decode("utf-8").rstrip("\r")
        except UnicodeDecodeError as e:
            tid = f"{source.stem}-{n:05d}"
            why = f"line {n} is not UTF-8 text (byte {e.start}: {e.reason})"
            tasks.append(Task(tid, f"{source.name}:{n}", "", str(source.parent), str(top), why))
            continue
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        tasks.append(_line_task(source, n, line.strip(), top))
    return tasks


def _line_task(source: Path, n: int, line: str, top: Path) -> Task:
    """One manifest line: a scene object, a JSON string naming a scene file, or a bare path
    (a line that is no JSON, has no braces and ends in .json); anything else fails."""
    where = f"{source.name}:{n}"
    tid = f"{source.stem}-{n:05d}"
    try:
        item: Any = json.loads(line)
    except json.JSONDecodeError as e:
        looks_like_path = line.endswith(".json") and not any(c in line for c in '{}[]"')
        if not looks_like_path:
            why = f"line {n} is not JSON ({e.msg} at column {e.colno}) nor a path to a .json file"
            return Task(tid, where, "", str(source.parent), str(top), why)
        item = line
    if isinstance(item, str):
        path = source.parent / item
        tid = f"{tid}-{Path(item).stem}"
        refusal = _confined("the scene", path, top)
        if refusal is not None:
            return Task(tid, item, "", str(source.parent), str(top), refusal)
        if not path.exists():
            return Task(tid, item, "", str(source.parent), str(top), f"no scene file {item!r}")
        text, error = _text(path)
        return Task(tid, item, text, str(path.resolve().parent), str(top), error)
    if not isinstance(item, dict):
        why = f"line {n} is a JSON {type(item).__name__}, not a scene object or a path"
        return Task(tid, where, "", str(source.parent), str(top), why)
    return Task(tid, where, json.dumps(item), str(source.parent), str(top))


def scene_hash(task: Task) -> str:
    """What the outputs depend on: the scene with its defaults filled in, and for `mesh.file`
    the model's bytes. Falls back to the raw text for scenes that do not validate."""
    h = hashlib.sha256()
    try:
        doc = parse_scene(task.text, allow_file=True)
        h.update(json.dumps(doc.model_dump(mode="json"), sort_keys=True).encode())
        model = _model_path(task, doc.mesh.file)
        if model is not None and _model_refusal(task, model) is None and model.is_file():
            h.update(model.read_bytes())
    except SceneInvalid:
        h.update(task.text.encode())
    if task.error is not None:
        h.update(task.error.encode())
    return h.hexdigest()


def _model_path(task: Task, file: str | None) -> Path | None:
    if file is None:
        return None
    model = Path(file)
    return model if model.is_absolute() else Path(task.base_dir) / model


def _model_refusal(task: Task, model: Path) -> str | None:
    return _confined("mesh.file", model, Path(task.root)) if task.root else None
