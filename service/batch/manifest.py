"""The batch's records: each scene's record.json (written last), the run's manifest (or its
shard's part), and `--merge`, which joins the parts."""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TextIO

from service.batch.tasks import Task, _read_json

MANIFEST = "manifest.json"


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


# A scene that a run had started but never recorded (the run was killed: out of memory, say) is
# tried again once; a second such run records it failed, so that one poison scene cannot stop a
# shard for good (every resume would try it first and die again)
MAX_ATTEMPTS = 2


def started(task: Task, out: Path, digest: str) -> int:
    """How many runs started this scene and never recorded it (its "started" mark), 0 for
    none (or a mark of another version of the scene)."""
    record_path = out / task.id / "record.json"
    try:
        record: dict[str, Any] = _read_json(record_path)
    except (OSError, ValueError):
        return 0
    if record.get("status") != "started" or record.get("scene_hash") != digest:
        return 0
    attempts = record.get("attempts", 1)
    return attempts if isinstance(attempts, int) and attempts > 0 else 1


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


def _summary(scenes: list[dict[str, Any]]) -> dict[str, int]:
    summary = {
        "scenes": len(scenes),
        "done": sum(s["status"] == "done" for s in scenes),
        "failed": sum(s["status"] == "failed" for s in scenes),
    }
    pending = sum(s["status"] == "pending" for s in scenes)
    if pending:  # an interrupted run: these are rendered by the next
        summary["pending"] = pending
    return summary


class PartsMissing(ValueError):
    """Not every shard has written its manifest part yet."""


def merge(
    out: Path,
    *,
    shards: int | None = None,
    wait: float = 0.0,
    poll: float = 5.0,
    stream: TextIO = sys.stderr,
) -> dict[str, Any]:
    """Join DIR/manifest.part-*-of-N.json into DIR/manifest.json, in the unsharded order.
    With `wait` seconds, missing parts are waited for (a merge Job started beside the Indexed
    Job); `shards` says how many to expect (else the parts' own N)."""
    deadline = time.monotonic() + wait
    said = ""
    while True:
        try:
            return _merge(out, shards)
        except PartsMissing as e:
            if time.monotonic() + poll > deadline:
                raise
            if str(e) != said:
                said = str(e)
                stream.write(f"toonlit batch --merge: {e}; waiting\n")
                stream.flush()
            time.sleep(poll)


def _merge(out: Path, shards: int | None) -> dict[str, Any]:
    parts = sorted(out.glob("manifest.part-*-of-*.json"))
    if not parts:
        raise PartsMissing(f"no manifest parts in {out}")
    counts = {int(p.stem.split("-of-")[1]) for p in parts}
    if len(counts) != 1:
        raise ValueError(f"manifest parts from different shard counts: {sorted(counts)}")
    (count,) = counts
    if shards is not None and count != shards:
        raise ValueError(f"manifest parts of {count} shards where {shards} were expected")
    found = {int(p.stem.split("part-")[1].split("-of-")[0]) for p in parts}
    if found != set(range(count)):
        missing = sorted(set(range(count)) - found)
        raise PartsMissing(
            f"shards {missing} of {count} (counting from 0) have no manifest part yet"
        )
    scenes: list[dict[str, Any]] = []
    for p in parts:
        scenes += _read_json(p)["scenes"]
    scenes.sort(key=lambda s: s["id"])
    manifest = {"shard": {"index": 0, "count": 1}, "scenes": scenes, "summary": _summary(scenes)}
    _write_atomic(out / MANIFEST, json.dumps(manifest, indent=1))
    return manifest


def sorted_scenes(manifest: dict[str, Any]) -> Iterable[dict[str, Any]]:
    return sorted(manifest["scenes"], key=lambda s: s["id"])
