"""Rendering the scenes a run has to do: one process, or a pool of spawned workers each with
its own GL context; a failed scene becomes a failed record, never the end of the run."""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import queue
import shutil
import signal
import sys
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any, TextIO

from renderer import budget
from renderer.cpus import usable_cpus
from renderer.errors import MemoryBusy, SceneError
from renderer.gl.context import GLUnavailable
from schemas.parse import SceneInvalid, parse_scene, scene_error
from service.batch.interruption import Interruption, ignore_in_workers
from service.batch.manifest import (
    MAX_ATTEMPTS,
    _entry,
    _manifest_name,
    _sha256,
    _summary,
    _write_atomic,
    is_done,
    started,
)
from service.batch.progress import Progress
from service.batch.shards import shard_of
from service.batch.tasks import (
    Task,
    _model_path,
    _model_refusal,
    discover,
    outside,
    scene_hash,
)


def render_task(task: Task, out: str) -> dict[str, Any]:
    """Render one scene into out/<id> (runs in a worker process with its own GL context)."""
    from service.render import charge_frames, render_document, write_outputs

    out_dir = Path(out)
    digest = task.digest or scene_hash(task)  # hashing validates the scene: once is enough
    t0 = time.perf_counter()
    base: dict[str, Any] = {"id": task.id, "source": task.source, "scene_hash": digest}
    target = out_dir / task.id
    if task.error is not None:
        return _failed(base, target, task.error)
    # the mark a killed run leaves behind (manifest.started): the next run knows this scene
    # was the one running, and tries it once more at most
    _write_mark(base, target, task.attempts)
    try:
        with budget.Budget(*scene_memory()) as spent, budget.scope(spent):
            doc = parse_scene(task.text, allow_file=True)
            charge_frames(doc, spent)  # frames x pixels and the outputs, before any decode
            model = _model_path(task, doc.mesh.file)
            refusal = _model_refusal(task, model) if model is not None else None
            if refusal is not None:
                return _failed(base, target, refusal)
            frames = None
            if doc.several():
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
    except MemoryBusy as e:
        return _failed(base, target, str(e))
    except SceneError as e:
        return _failed(base, target, str(scene_error(e)))
    except GLUnavailable as e:
        return _failed(base, target, f"no GL context: {e}")
    except Exception as e:  # one bad scene must not stop the batch
        return _failed(base, target, f"{type(e).__name__}: {e}")
    staging = out_dir / f".{task.id}.partial"
    try:
        shutil.rmtree(staging, ignore_errors=True)
        if frames is not None:
            from service.render import write_frames

            files = write_frames(results, frames, staging)
        else:
            files = write_outputs(result, staging)
        shutil.rmtree(target, ignore_errors=True)
        os.replace(staging, target)
    except OSError as e:
        # a full disk (or a folder another writer removed): this scene fails, its partial
        # folder goes, and the run goes on to write its manifest
        shutil.rmtree(staging, ignore_errors=True)
        return _failed(base, target, f"its outputs cannot be written: {e.strerror or e}")
    record = {
        **base,
        "status": "done",
        "outputs": [{"file": f, "sha256": _sha256(target / f)} for f in sorted(files)],
        "timings_ms": {**result.timings_ms, "total": round((time.perf_counter() - t0) * 1e3, 3)},
        "warnings": list(result.scene.warnings),
    }
    _write_atomic(target / "record.json", json.dumps(record, indent=1))
    return record


JOBS_ENV = "TOONLIT_BATCH_JOBS"  # set in each worker: how many share the process budget


def scene_memory() -> tuple[int, None, budget.Process]:
    """A batch scene's budget: TOONLIT_REQUEST_MEMORY_BYTES as a request's, granted by this
    worker process's share of TOONLIT_MEMORY_BYTES (the jobs divide it), so that a scene
    past the Job's memory is a failed record, not the end of the run."""
    jobs = max(int(os.environ.get(JOBS_ENV, "1")), 1)
    settings = _settings()
    return settings.request_memory_bytes, None, budget.Process(settings.memory_bytes // jobs)


def _settings() -> Any:
    from service.settings import Settings

    try:
        return Settings.from_env()
    except Exception:
        return Settings()


def _write_mark(base: dict[str, Any], target: Path, attempts: int) -> None:
    try:
        target.mkdir(parents=True, exist_ok=True)
        mark = {**base, "status": "started", "attempts": attempts, "outputs": []}
        _write_atomic(target / "record.json", json.dumps(mark, indent=1))
    except OSError:
        pass  # a full disk: the scene fails as it writes, and says so


def _failed(base: dict[str, Any], target: Path, message: str) -> dict[str, Any]:
    record = {**base, "status": "failed", "message": message, "outputs": []}
    try:
        target.mkdir(parents=True, exist_ok=True)
        _write_atomic(target / "record.json", json.dumps(record, indent=1))
    except OSError:
        pass  # a full disk: the manifest still names the failure
    return record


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
    with writer_lock(out, shard, stream):
        return _run(source, out, jobs=jobs, shard=shard, root=root, stream=stream)


@contextlib.contextmanager
def writer_lock(out: Path, shard: tuple[int, int], stream: TextIO) -> Iterator[None]:
    """One writer for each shard of an output folder: a second batch into the same folder
    and shard (a replacement pod starting while the old one stops) waits for the first to
    finish, then resumes from its records. Both used to abort, each on the other's
    `.partial` folder. Shards of one run write disjoint scenes, so they do not wait."""
    import fcntl

    with (out / f".toonlit-batch-{shard[0]}-of-{shard[1]}.lock").open("a") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            stream.write(f"waiting for the batch already writing to {out}\n")
            stream.flush()
            fcntl.flock(lock, fcntl.LOCK_EX)
        yield  # closing the file releases the lock


def _run(
    source: Path,
    out: Path,
    *,
    jobs: int | None,
    shard: tuple[int, int],
    root: Path | None,
    stream: TextIO,
) -> dict[str, Any]:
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
            continue
        tried = started(t, out, digest)
        if tried >= MAX_ATTEMPTS:
            base = {"id": t.id, "source": t.source, "scene_hash": digest}
            records[t.id] = _failed(
                base,
                out / t.id,
                f"{tried} runs stopped while rendering this scene (killed: out of memory?), so "
                "it is not tried again; remove its record.json to retry it",
            )
            continue
        todo.append(replace(t, digest=digest, attempts=tried + 1))
    jit = _jit_mode()  # before any context here sets GALLIVM_PERF itself
    progress = Progress(len(tasks), len(tasks) - len(todo), stream)
    if jobs is None:
        jobs = default_jobs(len(todo))
    stop = Interruption()
    try:
        with stop.installed():
            for record in _render_all(todo, out, jobs, stop):
                records[record["id"]] = record
                progress.update(record)
    finally:
        progress.close()
    left = [t for t in tasks if t.id not in records]
    scenes = [
        _entry(records[t.id])
        if t.id in records
        else {"id": t.id, "source": t.source, "status": "pending", "outputs": []}
        for t in tasks
    ]
    manifest: dict[str, Any] = {
        "shard": {"index": index, "count": count},
        "scenes": scenes,
        "summary": _summary(scenes),
        # this run's own counts: a resumed run skips what an earlier one rendered
        "run": {
            "rendered": progress.done,
            "failed": progress.failed,
            "skipped": progress.skipped,
            "left": len(left),
            "interrupted": stop.asked.is_set(),
        },
        "jobs": jobs,
        "jit": jit,
    }
    _write_atomic(out / _manifest_name(shard), json.dumps(manifest, indent=1))
    return {
        "manifest": manifest,
        "rendered": progress.done,
        "skipped": progress.skipped,
        "failed": progress.failed,
        "left": len(left),
        "interrupted": stop.asked.is_set(),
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


def _render_all(
    tasks: list[Task], out: Path, jobs: int, stop: Interruption
) -> Iterator[dict[str, Any]]:
    """Each task's record as it finishes. Once `stop` is asked, no new scene starts; the ones
    in hand finish (at most `jobs` are ever in hand)."""
    if jobs <= 1 or len(tasks) <= 1:
        for t in tasks:
            if stop.asked.is_set():
                return
            yield render_task(t, str(out))
        return
    # spawn, not fork: a GL context does not survive fork, and each process makes its own
    ctx = multiprocessing.get_context("spawn")
    start = (os.getpid(), jobs)
    finished: queue.Queue[Any] = queue.Queue()
    # the workers start with Ctrl-C ignored (an ignored signal stays ignored across the exec
    # and Python keeps it so): one arriving while a worker was still starting, before its
    # initializer ignored it, printed that worker's KeyboardInterrupt traceback
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        pool = ctx.Pool(processes=jobs, initializer=_worker_start, initargs=start)
    finally:
        signal.signal(signal.SIGINT, previous)
    with pool:
        pending = list(reversed(tasks))
        in_hand = 0
        while pending or in_hand:
            # handed out one a worker, so that a stop leaves no queue of scenes behind
            while pending and in_hand < jobs and not stop.asked.is_set():
                pool.apply_async(
                    _render_star,
                    ((pending.pop(), str(out)),),
                    callback=finished.put,
                    error_callback=finished.put,
                )
                in_hand += 1
            if not in_hand:
                break  # stopped, and the scenes in hand are done
            try:
                got = finished.get(timeout=0.2)
            except queue.Empty:
                continue
            in_hand -= 1
            if isinstance(got, BaseException):
                raise got
            yield got
        # nothing in hand: the workers leave as they would after their last task
        pool.close()
        pool.join()


def default_jobs(scenes: int, cpus: int | None = None) -> int:
    """--jobs when it is not given. Measured on 2 cores (llvmpipe, rasteriser threads split):
    40 standard scenes took 2.4-2.8 s in one process and 3.2-3.5 s in two (a spawned worker's
    start-up, 1-3 s, is not paid back), 16 heavy ones (1024x1024, reference, pixel rate) about
    the same either way. So: one job up to 2 cores; above, a job for every 2 cores (each with 2
    rasteriser threads) but no more than one for every 8 scenes to render, so that a worker's
    start-up is shared by enough renders. Not measured on more cores here: docs/batch.md says so.
    Cores are the ones this process may use: the affinity mask and the cgroup's CPU quota
    (renderer.cpus), not the node's."""
    cores = cpus or usable_cpus()
    if cores <= 2:
        return 1
    return max(1, min(cores // 2, scenes // 8))


def rasteriser_threads(jobs: int, cpus: int | None = None) -> int:
    """llvmpipe's rasteriser threads for each of `jobs` workers: the machine's cores split
    between them (each llvmpipe starts one thread a core, so two workers' threads fought over
    2 cores: 25-43% slower than one job)."""
    return max(1, (cpus or usable_cpus()) // max(1, jobs))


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
    os.environ[JOBS_ENV] = str(jobs)  # the worker's share of the process budget (scene_memory)
    ignore_in_workers()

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
