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
from dataclasses import dataclass, replace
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
    root: str = ""  # every file the scene reads lies inside (resolved); "" for none
    error: str | None = None  # why the input cannot be a scene: the task fails with it
    digest: str = ""  # scene_hash, once the batch has computed it to skip finished scenes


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


def _text(path: Path) -> tuple[str, str | None]:
    """A scene file's text, or why it cannot be read (not UTF-8, unreadable)."""
    try:
        return path.read_bytes().decode("utf-8"), None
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
        if not path.is_file():
            return Task(tid, item, "", str(source.parent), str(top), f"no scene file {item!r}")
        text, error = _text(path)
        return Task(tid, item, text, str(path.resolve().parent), str(top), error)
    if not isinstance(item, dict):
        why = f"line {n} is a JSON {type(item).__name__}, not a scene object or a path"
        return Task(tid, where, "", str(source.parent), str(top), why)
    return Task(tid, where, json.dumps(item), str(source.parent), str(top))


def shard_of(task_id: str, count: int) -> int:
    """A stable assignment of a scene to one of `count` shards (by a hash of its id)."""
    return int(hashlib.sha256(task_id.encode()).hexdigest()[:12], 16) % count


def parse_shard(text: str | None, environ: dict[str, str] | None = None) -> tuple[int, int]:
    """`--shard I/N` (I counts from 0 to N-1), or a Kubernetes Indexed Job's
    JOB_COMPLETION_INDEX / JOB_COMPLETIONS (the same convention)."""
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
        raise ValueError(
            f"shard {i}/{n}: shards count from 0, as a Kubernetes Indexed Job's "
            f"JOB_COMPLETION_INDEX does: I is 0 to {max(n - 1, 0)} for N = {n}"
        )
    return i, n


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
    digest = task.digest or scene_hash(task)  # hashing validates the scene: once is enough
    t0 = time.perf_counter()
    base: dict[str, Any] = {"id": task.id, "source": task.source, "scene_hash": digest}
    target = out_dir / task.id
    if task.error is not None:
        return _failed(base, target, task.error)
    try:
        doc = parse_scene(task.text, allow_file=True)
        model = _model_path(task, doc.mesh.file)
        refusal = _model_refusal(task, model) if model is not None else None
        if refusal is not None:
            return _failed(base, target, refusal)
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
    """Progress of the scenes a run renders (the skipped ones are counted once, up front): a
    tqdm bar on a terminal; elsewhere (logs, CI) plain lines, about one per tenth of the run.
    Rate and ETA come from the renders seen so far, from the first one's end on, so that the
    workers' start-up does not inflate the first estimate."""

    def __init__(self, total: int, skipped: int, stream: TextIO = sys.stderr) -> None:
        self.total = total
        self.skipped = skipped
        self.todo = total - skipped
        self.stream = stream
        self.done = self.failed = 0
        self.t_first: float | None = None
        self.tty = stream.isatty()
        self._printed = -1
        self.bar: Any = None
        if self.tty and self.todo:
            from tqdm import tqdm

            self.bar = tqdm(
                total=self.todo, file=stream, unit="scene", desc="rendering", dynamic_ncols=True
            )
        if skipped:
            self._write(f"{skipped} of {total} scenes already done: skipped")

    def _write(self, line: str) -> None:
        if self.bar is not None:
            self.bar.write(line, file=self.stream)
        else:
            self.stream.write(line + "\n")
            self.stream.flush()

    def update(self, record: dict[str, Any]) -> None:
        if record["status"] == "done":
            self.done += 1
        else:
            self.failed += 1
        if self.t_first is None:
            self.t_first = time.perf_counter()
        if self.bar is not None:
            self.bar.set_postfix(failed=self.failed, refresh=False)
            self.bar.update(1)
            return
        n = self.done + self.failed
        step = max(1, self.todo // 10)
        if n // step != self._printed or n == self.todo:
            self._printed = n // step
            self._line()

    def rate(self) -> float | None:
        """Scenes a second over the renders after the first, None before there are two."""
        n = self.done + self.failed
        if self.t_first is None or n < 2:
            return None
        elapsed = time.perf_counter() - self.t_first
        return (n - 1) / elapsed if elapsed > 0 else None

    def _line(self) -> None:
        n = self.done + self.failed
        width = 30
        filled = int(width * n / self.todo) if self.todo else width
        rate = self.rate()
        eta = f"{(self.todo - n) / rate:.0f}s" if rate else "?"
        speed = f"{rate:.1f} scenes/s" if rate else "? scenes/s"
        self._write(
            f"[{'#' * filled}{'.' * (width - filled)}] {n}/{self.todo} done {self.done}, "
            f"failed {self.failed}, skipped {self.skipped}, {speed}, ETA {eta}"
        )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.todo and self._printed < 0:
            self._line()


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
    jobs: int | None = 1,
    shard: tuple[int, int] = (0, 1),
    root: Path | None = None,
    stream: TextIO = sys.stderr,
) -> dict[str, Any]:
    if source.is_dir() and not outside(source, out):
        raise ValueError(f"--out {out} is the source folder or inside it: give another folder")
    out.mkdir(parents=True, exist_ok=True)
    everything = sorted(discover(source, root=root, exclude=out), key=lambda t: t.id)
    ids = [t.id for t in everything]
    if len(set(ids)) != len(ids):
        raise ValueError("two scenes map to the same id; rename one of them")
    index, count = shard
    tasks = [t for t in everything if shard_of(t.id, count) == index]
    records: dict[str, dict[str, Any]] = {}
    todo: list[Task] = []
    for t in tasks:
        digest = scene_hash(t)
        done = is_done(t, out, digest)
        if done is not None:
            records[t.id] = done
        else:
            todo.append(replace(t, digest=digest))
    jit = _jit_mode()  # before any context here sets GALLIVM_PERF itself
    progress = Progress(len(tasks), len(tasks) - len(todo), stream)
    if jobs is None:
        jobs = default_jobs(len(todo))
    try:
        for record in _render_all(todo, out, jobs):
            records[record["id"]] = record
            progress.update(record)
    finally:
        progress.close()
    scenes = [_entry(records[t.id]) for t in tasks]
    manifest: dict[str, Any] = {
        "shard": {"index": index, "count": count},
        "scenes": scenes,
        "summary": _summary(scenes),
        "jobs": jobs,
        "jit": jit,
    }
    _write_atomic(out / _manifest_name(shard), json.dumps(manifest, indent=1))
    return {
        "manifest": manifest,
        "rendered": progress.done,
        "skipped": progress.skipped,
        "failed": progress.failed,
        "jobs": jobs,
    }


def _jit_mode() -> str:
    """The llvmpipe JIT mode the run's renderers were made in (GALLIVM_PERF as the user set
    it wins; see renderer.gl.context.configure_driver)."""
    from renderer.envflags import env_flag
    from renderer.gl.context import JIT_OPTIMISE_ENV

    if "GALLIVM_PERF" in os.environ and not env_flag(JIT_OPTIMISE_ENV, os.environ):
        return f"GALLIVM_PERF={os.environ['GALLIVM_PERF']}"
    return "optimising" if env_flag(JIT_OPTIMISE_ENV, os.environ) else "nopt"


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
    start = (os.getpid(), jobs)
    with ctx.Pool(processes=jobs, initializer=_worker_start, initargs=start) as pool:
        yield from pool.imap_unordered(_render_star, [(t, str(out)) for t in tasks])


def default_jobs(scenes: int, cpus: int | None = None) -> int:
    """--jobs when it is not given. Measured on 2 cores (llvmpipe, rasteriser threads split):
    40 standard scenes took 2.4-2.8 s in one process and 3.2-3.5 s in two (a spawned worker's
    start-up, 1-3 s, is not paid back), 16 heavy ones (1024x1024, reference, pixel rate) about
    the same either way. So: one job up to 2 cores; above, a job for every 2 cores (each with 2
    rasteriser threads) but no more than one for every 8 scenes to render, so that a worker's
    start-up is shared by enough renders. Not measured on more cores here: the README says so."""
    cores = cpus or os.cpu_count() or 1
    if cores <= 2:
        return 1
    return max(1, min(cores // 2, scenes // 8))


def rasteriser_threads(jobs: int, cpus: int | None = None) -> int:
    """llvmpipe's rasteriser threads for each of `jobs` workers: the machine's cores split
    between them (each llvmpipe starts one thread a core, so two workers' threads fought over
    2 cores: 25-43% slower than one job)."""
    return max(1, (cpus or os.cpu_count() or 1) // max(1, jobs))


def _worker_start(parent: int, jobs: int = 1) -> None:
    """A worker ends with the run: killed by the kernel the moment its parent dies (Linux's
    PR_SET_PDEATHSIG), and, where that is not offered, by a watchdog that sees the parent
    gone within half a second. A worker that outlived a SIGKILLed run went on writing
    records for seconds. Its llvmpipe gets its share of the cores, unless LP_NUM_THREADS is
    set (read when the GL context is made, after this)."""
    import ctypes
    import signal
    import threading

    os.environ.setdefault("LP_NUM_THREADS", str(rasteriser_threads(jobs)))

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="toonlit-parent-watch", daemon=True).start()


def _render_star(args: tuple[Task, str]) -> dict[str, Any]:
    return render_task(*args)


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
