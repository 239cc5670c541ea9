"""`toonlit batch`: render many scenes with a progress bar, resumably, sharded for Kubernetes.

Layout of DIR:
    DIR/<id>/final.png ...       the scene's images and vertices.json
    DIR/<id>/record.json         status, scene hash, output sha256s, timings (written last)
    DIR/manifest.json            every scene of the run (or DIR/manifest.part-I-of-N.json
                                 for shard I of N; `--merge DIR` joins the parts)

A scene whose record says done, whose scene hash matches, and whose outputs exist with the
recorded sha256 is skipped. Outputs are written into a temporary folder and renamed into place
before the record, so a run killed part-way leaves either a complete scene or none.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import shutil
import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from renderer.errors import SceneError
from renderer.gl.context import GLUnavailable
from schemas.parse import SceneInvalid, parse_scene, scene_error

MANIFEST = "manifest.json"


@dataclass(frozen=True)
class Task:
    id: str
    source: str  # where the scene came from: a file, or manifest:line
    text: str  # the scene JSON
    base_dir: str  # resolves mesh.file


def _read_json(path: Path) -> Any:
    return json.loads(path.read_text())


def discover(source: Path) -> list[Task]:
    """Scenes from a directory of *.json files (recursively, sorted) or a JSON-lines manifest
    whose lines are scene objects or scene paths (relative to the manifest)."""
    tasks: list[Task] = []
    if source.is_dir():
        for path in sorted(source.rglob("*.json")):
            rel = path.relative_to(source).with_suffix("")
            tasks.append(
                Task(
                    rel.as_posix().replace("/", "__"), str(path), path.read_text(), str(path.parent)
                )
            )
        return tasks
    for n, line in enumerate(source.read_text().splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        try:
            item = json.loads(line)
        except json.JSONDecodeError:
            item = line.strip()  # a bare path
        if isinstance(item, str):
            path = (source.parent / item).resolve()
            text = path.read_text() if path.is_file() else json.dumps({"__missing__": item})
            tasks.append(Task(f"{source.stem}-{n:05d}-{path.stem}", item, text, str(path.parent)))
        else:
            tasks.append(
                Task(
                    f"{source.stem}-{n:05d}",
                    f"{source.name}:{n}",
                    json.dumps(item),
                    str(source.parent),
                )
            )
    return tasks


def shard_of(task_id: str, count: int) -> int:
    """A stable assignment of a scene to one of `count` shards (by a hash of its id)."""
    return int(hashlib.sha256(task_id.encode()).hexdigest()[:12], 16) % count


def parse_shard(text: str | None, environ: dict[str, str] | None = None) -> tuple[int, int]:
    """`--shard I/N`, or a Kubernetes Indexed Job's JOB_COMPLETION_INDEX / JOB_COMPLETIONS."""
    env = os.environ if environ is None else environ
    if text is None and "JOB_COMPLETION_INDEX" in env and "JOB_COMPLETIONS" in env:
        text = f"{env['JOB_COMPLETION_INDEX']}/{env['JOB_COMPLETIONS']}"
    if text is None:
        return 0, 1
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise ValueError(f"shard must be I/N, got {text!r}") from None
    if not (n >= 1 and 0 <= i < n):
        raise ValueError(f"shard {i}/{n}: need 0 <= I < N")
    return i, n


def scene_hash(task: Task) -> str:
    """What the outputs depend on: the scene with its defaults filled in, and for `mesh.file`
    the model's bytes. Falls back to the raw text for scenes that do not validate."""
    h = hashlib.sha256()
    try:
        doc = parse_scene(task.text, allow_file=True)
        h.update(json.dumps(doc.model_dump(mode="json"), sort_keys=True).encode())
        if doc.mesh.file is not None:
            model = Path(doc.mesh.file)
            model = model if model.is_absolute() else Path(task.base_dir) / model
            if model.is_file():
                h.update(model.read_bytes())
    except SceneInvalid:
        h.update(task.text.encode())
    return h.hexdigest()


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def is_done(task: Task, out: Path, digest: str) -> dict[str, Any] | None:
    record_path = out / task.id / "record.json"
    if not record_path.is_file():
        return None
    try:
        record: dict[str, Any] = _read_json(record_path)
    except (OSError, json.JSONDecodeError):
        return None
    if record.get("status") != "done" or record.get("scene_hash") != digest:
        return None
    for item in record.get("outputs", []):
        f = out / task.id / item["file"]
        if not f.is_file() or _sha256(f) != item["sha256"]:
            return None
    return record


def render_task(task: Task, out: str) -> dict[str, Any]:
    """Render one scene into out/<id> (runs in a worker process with its own GL context)."""
    from service.render import render_document, write_outputs

    out_dir = Path(out)
    digest = scene_hash(task)
    t0 = time.perf_counter()
    base: dict[str, Any] = {"id": task.id, "source": task.source, "scene_hash": digest}
    target = out_dir / task.id
    try:
        doc = parse_scene(task.text, allow_file=True)
        frames = None
        if doc.views is not None or doc.turntable is not None:
            from service.render import render_frames

            results, frames = render_frames(doc, base_dir=Path(task.base_dir))
            result = results[0]
        else:
            result = render_document(doc, base_dir=Path(task.base_dir))
    except SceneInvalid as e:
        return _failed(
            base,
            target,
            "; ".join(
                f"{'.'.join(map(str, x['loc'])) or '(document)'}: {x['msg']}" for x in e.errors
            ),
        )
    except SceneError as e:
        return _failed(base, target, str(scene_error(e)))
    except GLUnavailable as e:
        return _failed(base, target, f"no GL context: {e}")
    except Exception as e:  # one bad scene must not stop the batch
        return _failed(base, target, f"{type(e).__name__}: {e}")
    staging = out_dir / f".{task.id}.partial"
    shutil.rmtree(staging, ignore_errors=True)
    if frames is not None:
        from service.render import write_frames

        files = write_frames(results, frames, staging)
    else:
        files = write_outputs(result, staging)
    shutil.rmtree(target, ignore_errors=True)
    os.replace(staging, target)
    record = {
        **base,
        "status": "done",
        "outputs": [{"file": f, "sha256": _sha256(target / f)} for f in sorted(files)],
        "timings_ms": {**result.timings_ms, "total": round((time.perf_counter() - t0) * 1e3, 3)},
        "warnings": list(result.scene.warnings),
    }
    _write_atomic(target / "record.json", json.dumps(record, indent=1))
    return record


def _failed(base: dict[str, Any], target: Path, message: str) -> dict[str, Any]:
    record = {**base, "status": "failed", "message": message, "outputs": []}
    target.mkdir(parents=True, exist_ok=True)
    _write_atomic(target / "record.json", json.dumps(record, indent=1))
    return record


class Progress:
    """A one-line progress bar: done, failed, rate, ETA. Plain lines when not on a terminal."""

    def __init__(self, total: int, stream: TextIO = sys.stderr) -> None:
        self.total = total
        self.stream = stream
        self.done = self.failed = self.skipped = 0
        self.t0 = time.perf_counter()
        self.tty = stream.isatty()
        self._last_line = -1

    def update(self, record: dict[str, Any], skipped: bool = False) -> None:
        if skipped:
            self.skipped += 1
        elif record["status"] == "done":
            self.done += 1
        else:
            self.failed += 1
        self.show()

    def show(self, final: bool = False) -> None:
        n = self.done + self.failed + self.skipped
        elapsed = time.perf_counter() - self.t0
        worked = self.done + self.failed
        rate = worked / elapsed if elapsed > 0 and worked else 0.0
        eta = (self.total - n) / rate if rate else 0.0
        width = 30
        filled = int(width * n / self.total) if self.total else width
        line = (
            f"[{'#' * filled}{'.' * (width - filled)}] {n}/{self.total} done {self.done}, "
            f"failed {self.failed}, skipped {self.skipped}, {rate:.1f} scenes/s, ETA {eta:.0f}s"
        )
        if self.tty:
            self.stream.write("\r" + line + ("\n" if final else ""))
        else:
            step = max(1, self.total // 10)
            if final or n // step != self._last_line:
                self._last_line = n // step
                self.stream.write(line + "\n")
        self.stream.flush()


def _manifest_name(shard: tuple[int, int]) -> str:
    i, n = shard
    return MANIFEST if n == 1 else f"manifest.part-{i}-of-{n}.json"


def _entry(record: dict[str, Any]) -> dict[str, Any]:
    entry: dict[str, Any] = {
        k: record[k] for k in ("id", "source", "status", "scene_hash", "outputs") if k in record
    }
    if "message" in record:
        entry["message"] = record["message"]
    entry["timings_ms"] = record.get("timings_ms", {})
    return entry


def run(
    source: Path,
    out: Path,
    *,
    jobs: int = 1,
    shard: tuple[int, int] = (0, 1),
    stream: TextIO = sys.stderr,
) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    everything = sorted(discover(source), key=lambda t: t.id)
    ids = [t.id for t in everything]
    if len(set(ids)) != len(ids):
        raise ValueError("two scenes map to the same id; rename one of them")
    index, count = shard
    tasks = [t for t in everything if shard_of(t.id, count) == index]
    progress = Progress(len(tasks), stream)
    records: dict[str, dict[str, Any]] = {}
    todo: list[Task] = []
    for t in tasks:
        done = is_done(t, out, scene_hash(t))
        if done is not None:
            records[t.id] = done
            progress.update(done, skipped=True)
        else:
            todo.append(t)
    for record in _render_all(todo, out, jobs):
        records[record["id"]] = record
        progress.update(record)
    progress.show(final=True)
    scenes = [_entry(records[t.id]) for t in tasks]
    manifest: dict[str, Any] = {
        "shard": {"index": index, "count": count},
        "scenes": scenes,
        "summary": _summary(scenes),
    }
    _write_atomic(out / _manifest_name(shard), json.dumps(manifest, indent=1))
    return {
        "manifest": manifest,
        "rendered": progress.done + progress.failed,
        "skipped": progress.skipped,
        "failed": progress.failed,
    }


def _summary(scenes: list[dict[str, Any]]) -> dict[str, int]:
    return {
        "scenes": len(scenes),
        "done": sum(s["status"] == "done" for s in scenes),
        "failed": sum(s["status"] == "failed" for s in scenes),
    }


def _render_all(tasks: list[Task], out: Path, jobs: int) -> Iterator[dict[str, Any]]:
    if jobs <= 1 or len(tasks) <= 1:
        for t in tasks:
            yield render_task(t, str(out))
        return
    # spawn, not fork: a GL context does not survive fork, and each process makes its own
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(processes=jobs) as pool:
        yield from pool.imap_unordered(_render_star, [(t, str(out)) for t in tasks])


def _render_star(args: tuple[Task, str]) -> dict[str, Any]:
    return render_task(*args)


def merge(out: Path) -> dict[str, Any]:
    """Join DIR/manifest.part-*-of-N.json into DIR/manifest.json, in the unsharded order."""
    parts = sorted(out.glob("manifest.part-*-of-*.json"))
    if not parts:
        raise ValueError(f"no manifest parts in {out}")
    counts = {int(p.stem.split("-of-")[1]) for p in parts}
    if len(counts) != 1:
        raise ValueError(f"manifest parts from different shard counts: {sorted(counts)}")
    (count,) = counts
    found = {int(p.stem.split("part-")[1].split("-of-")[0]) for p in parts}
    if found != set(range(count)):
        missing = sorted(set(range(count)) - found)
        raise ValueError(f"shards {missing} of {count} have no manifest part yet")
    scenes: list[dict[str, Any]] = []
    for p in parts:
        scenes += _read_json(p)["scenes"]
    scenes.sort(key=lambda s: s["id"])
    manifest = {"shard": {"index": 0, "count": 1}, "scenes": scenes, "summary": _summary(scenes)}
    _write_atomic(out / MANIFEST, json.dumps(manifest, indent=1))
    return manifest


def sorted_scenes(manifest: dict[str, Any]) -> Iterable[dict[str, Any]]:
    return sorted(manifest["scenes"], key=lambda s: s["id"])
