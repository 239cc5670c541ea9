"""The third hostile audit (issue 34): memory bounded for the whole process, stored models kept
per tenant, no 500s. Each case is a byte-built file or a few bytes of JSON; against a real
`toonlit serve` it is checked for its status, the server's peak RSS growth (sampled through
/proc while it runs) and that another client's small render answers beside it in under 2 s."""

from __future__ import annotations

import base64
import contextlib
import http.client
import json
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from renderer import budget
from renderer.errors import LimitError, MemoryBusy
from service.http.app import create_app
from service.models import ModelStore, held_bytes
from service.settings import Settings
from tests import hostile_files as hostile
from tests.test_abuse import serve  # noqa: F401 - the fixture
from tests.test_hostile import _reset_peak, _rss, _state

SMALL = {"mesh": {"builtin": "cube"}, "image": {"width": 16, "height": 16}}
MiB = 1 << 20


def _post(url: str, scene: dict[str, Any], glb: bytes | None = None, accept: str = "image/png",
          key: str | None = None, timeout: float = 120) -> tuple[int, bytes, dict[str, str]]:  # fmt: skip
    if glb is not None:
        scene = {**scene, "mesh": {"glb": base64.b64encode(glb).decode()}}
    headers = {"Content-Type": "application/json", "Accept": accept}
    if key:
        headers["Authorization"] = f"Bearer {key}"
    req = urllib.request.Request(url + "/v1/render", json.dumps(scene).encode(), headers)
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, r.read(), {k.lower(): v for k, v in r.headers.items()}
    except urllib.error.HTTPError as e:
        return e.code, e.read(), {k.lower(): v for k, v in e.headers.items()}


class Beside:
    """Another client's small render, again and again, while a hostile request runs: the
    slowest answer it got, and that each was a 200."""

    def __init__(self, url: str) -> None:
        self.url, self.worst, self.statuses = url, 0.0, set()
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._run)

    def _run(self) -> None:
        while not self.done.is_set():
            t0 = time.perf_counter()
            status = _post(self.url, SMALL)[0]
            self.worst = max(self.worst, time.perf_counter() - t0)
            self.statuses.add(status)
            time.sleep(0.05)

    def __enter__(self) -> Beside:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.done.set()
        self.thread.join(60)


def _case(s: Any, scene: dict[str, Any], glb: bytes | None = None, accept: str = "image/png"
          ) -> tuple[int, bytes, int, float]:  # fmt: skip
    """The case's status and body, the server's peak RSS growth, and the slowest small render
    beside it (seconds)."""
    pid = s.proc.pid
    _reset_peak(pid)
    before = _rss(pid, "VmRSS")
    with Beside(s.url) as beside:
        status, body, _ = _post(s.url, scene, glb, accept)
        time.sleep(0.3)  # one more small render after the case's answer
    assert beside.statuses == {200}, beside.statuses
    return status, body, _rss(pid, "VmHWM") - before, beside.worst


def test_hostile_requests_against_the_server(serve: Any) -> None:  # noqa: F811
    budget_bytes = 256 * MiB
    s = serve(
        request_memory_bytes=str(budget_bytes), render_timeout="20", memory_bytes=str(1 << 30)
    )
    assert _post(s.url, SMALL)[0] == 200  # warm: the GL context and the programs
    # 1. the pose bomb: 300k vertices posed 64 times; each pose is charged before it is made
    status, body, peak, worst = _case(
        s, {"image": {"width": 64, "height": 64}, "animation": {"frames": 64}},
        hostile.pose_bomb(300_000),
    )  # fmt: skip
    assert status == 413 and "pose" in json.loads(body)["detail"], body[:300]
    # the poses are charged, the placing's transients and the small renders beside it are not:
    # one fresh-clone run here grew 323 MiB under a 256 MiB budget (+67 MiB)
    assert peak < budget_bytes + 128 * MiB and worst < 2.0, (peak >> 20, worst)
    # 2. the sampler fan-out: one translucent 512 px image behind 108 OPAQUE samplers, read
    # by 4 of the scene's texture slots: one copy, one upload (it was 432 of each)
    fan = {
        "image": {"width": 64, "height": 64},
        "textures": [{"material": "baseColor"}] * 4,
        "texgens": [{"source": "uv0"}],
    }
    status, body, peak, worst = _case(s, fan, hostile.sampler_fan_out(512))
    assert status == 200, body[:300]
    assert peak < 96 * MiB and worst < 2.0, (peak >> 20, worst)
    # 3. a sheet of two 2048 px views with `columns: 64` is two cells wide, not 64
    sheet = {
        **SMALL,
        "image": {"width": 2048, "height": 2048},
        "views": [{"azimuth": 0}, {"azimuth": 90}],
        "sheet": {"columns": 64},
    }
    status, body, peak, worst = _case(s, sheet)
    assert status == 200 and body[16:24] == (4096).to_bytes(4, "big") + (2048).to_bytes(4, "big")
    assert peak < budget_bytes and worst < 2.0, (peak >> 20, worst)


def test_requests_together_are_bounded_by_the_process_budget(serve: Any) -> None:  # noqa: F811
    """Two requests that each fit their own budget but not beside each other: one is a 503
    with Retry-After, naming TOONLIT_MEMORY_BYTES, and every byte is given back after."""
    s = serve(request_memory_bytes=str(1 << 30), memory_bytes=str(300 * MiB), render_timeout="30")
    big = {
        **SMALL,
        "image": {"width": 2048, "height": 2048},
        "views": [{"azimuth": a} for a in (0, 90)],
    }
    answers: list[tuple[int, bytes, dict[str, str]]] = []
    threads = [
        threading.Thread(target=lambda: answers.append(_post(s.url, big, accept="application/zip")))
        for _ in range(3)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    statuses = sorted(a[0] for a in answers)
    assert 200 in statuses and 503 in statuses, statuses
    busy = next(a for a in answers if a[0] == 503)
    assert busy[2]["retry-after"].isdigit()
    assert "TOONLIT_MEMORY_BYTES" in json.loads(busy[1])["detail"]
    # the grants went back once the answers were sent
    deadline = time.time() + 10
    while _gauge(s, "toonlit_memory_granted_bytes") != 0 and time.time() < deadline:
        time.sleep(0.2)
    assert _gauge(s, "toonlit_memory_granted_bytes") == 0
    assert _gauge(s, "toonlit_memory_refusals") >= 1
    # a request that could never fit the process is a 413, not a 503 to retry forever
    huge = {
        **SMALL,
        "image": {"width": 4096, "height": 4096},
        "views": [{"azimuth": a} for a in (0, 90)],
    }
    status, body, _ = _post(s.url, huge)
    assert status == 413 and "TOONLIT_MEMORY_BYTES" in json.loads(body)["detail"]


def _gauge(s: Any, name: str) -> float:
    line = next(x for x in s.metrics().splitlines() if x.startswith(name + " "))
    return float(line.split()[1])


def test_the_process_account_grants_refuses_and_takes_back() -> None:
    memory = budget.Process(100)
    a = budget.Budget(80, process=memory)
    a.charge(60, ("image",), "a")
    b = budget.Budget(80, process=memory)
    with pytest.raises(MemoryBusy):
        b.charge(50, ("image",), "b")  # fits b, not beside a
    with pytest.raises(LimitError):
        budget.Budget(None, process=memory).charge(101, ("image",), "c")  # never fits
    assert memory.used == 60 and memory.refused == 1
    a.close()
    a.close()  # twice is once
    assert memory.used == 0
    with b:
        b.charge(50, ("image",), "b")
        assert memory.used == 50
    assert memory.used == 0
    assert budget.default_process_bytes(4 << 30) == 3 << 30  # a 4 GiB pod: 1 GiB margin
    assert budget.default_process_bytes(1 << 30) == 512 * MiB  # at least 512 MiB of margin


def test_the_cgroup_limit_sizes_the_default(tmp_path: Path) -> None:
    (tmp_path / "memory.max").write_text("4294967296\n")
    assert budget.cgroup_limit(tmp_path) == 4 << 30
    (tmp_path / "memory.max").write_text("max\n")
    assert budget.cgroup_limit(tmp_path) is None


# ---------------------------------------------------------------------------- the model store


def _store(c: TestClient, glb: bytes, key: str | None = None) -> Any:
    headers = {"Content-Type": "model/gltf-binary"}
    if key:
        headers["Authorization"] = f"Bearer {key}"
    return c.post("/v1/models", content=glb, headers=headers)


def _auth(key: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


def test_stored_models_are_kept_per_tenant(assets: Path) -> None:
    duck = (assets / "Duck.glb").read_bytes()
    settings = Settings(api_keys="key-a,key-b", model_store_bytes=64 * MiB)
    with TestClient(create_app(settings), base_url="http://localhost") as c:
        r = _store(c, duck, "key-a")
        assert r.status_code == 201, r.text
        ident = r.json()["id"]
        # the Location it answers exists
        info = c.get(r.headers["Location"], headers=_auth("key-a"))
        assert info.status_code == 200 and info.json()["bytes"] == len(duck)
        scene = {**SMALL, "mesh": {"model": ident}}
        assert c.post("/v1/render", json=scene, headers=_auth("key-a")).status_code == 200
        # key B: A's id answers exactly as an id nobody stored
        nobody = "sha256:" + "0" * 64
        for path in (f"/v1/models/{ident}", f"/v1/models/{nobody}"):
            got = c.get(path, headers=_auth("key-b"))
            assert got.status_code == 404
        theirs = c.get(f"/v1/models/{ident}", headers=_auth("key-b")).json()
        unknown = c.get(f"/v1/models/{nobody}", headers=_auth("key-b")).json()
        assert theirs["detail"].replace(ident, "X") == unknown["detail"].replace(nobody, "X")
        rendered = c.post("/v1/render", json=scene, headers=_auth("key-b"))
        assert rendered.status_code == 404
        assert c.delete(f"/v1/models/{ident}", headers=_auth("key-b")).status_code == 404
        # B's uploads fill B's quarter and never evict A's model
        store: ModelStore = c.app.state.model_store  # type: ignore[attr-defined]
        for k in range(40):
            glb = duck + b" " * (4 * (k + 1))  # distinct bytes, still a GLB (padding after it)
            _store(c, glb, "key-b")
        assert store.tenant_usage("key-b") <= store.tenant_budget
        assert c.get(f"/v1/models/{ident}", headers=_auth("key-a")).status_code == 200
        # delete, then it is gone
        assert c.delete(f"/v1/models/{ident}", headers=_auth("key-a")).status_code == 204
        assert c.get(f"/v1/models/{ident}", headers=_auth("key-a")).status_code == 404
        assert c.get("/v1/models/not-an-id", headers=_auth("key-a")).status_code == 422


def test_a_stored_model_keeps_one_decoded_mesh_counted_whole() -> None:
    """480 distinct animation times of one stored model once kept a mesh each, uncounted by
    the store's budget; now the store holds one, and counts all it holds."""
    from service.bench.frames import walker_glb

    glb = walker_glb()
    settings = Settings(model_store_bytes=32 * MiB)
    with TestClient(create_app(settings), base_url="http://localhost") as c:
        ident = _store(c, glb).json()["id"]
        store: ModelStore = c.app.state.model_store  # type: ignore[attr-defined]
        memory: budget.Process = c.app.state.memory  # type: ignore[attr-defined]
        for k in range(12):
            scene = {**SMALL, "mesh": {"model": ident}, "animation": {"time": k / 12}}
            assert c.post("/v1/render", json=scene).status_code == 200
        assert store.decodes == 12 and len(store) == 1
        entry = next(iter(store._models.values()))
        assert entry.mesh is not None
        # the entry counts every array it holds, and the process account holds the same
        assert entry.decoded_bytes == held_bytes(entry.mesh)
        arrays = sum(v.nbytes for v in vars(entry.mesh).values() if hasattr(v, "nbytes"))
        assert entry.decoded_bytes >= arrays
        assert store.bytes == entry.size and memory.used == store.bytes
        # the same time again is served from the store
        again = {**SMALL, "mesh": {"model": ident}, "animation": {"time": 11 / 12}}
        assert c.post("/v1/render", json=again).status_code == 200 and store.decodes == 12
        assert c.delete(f"/v1/models/{ident}").status_code == 204
        assert store.bytes == 0 and memory.used == 0


# ------------------------------------------------------------------------------ 500s no more


@pytest.mark.parametrize(
    ("glb", "scene", "status"),
    [
        (hostile.odd_codes({"wrapS": [10497]}), {}, 422),
        (hostile.odd_codes({"wrapT": {"a": 1}}), {}, 422),
        (hostile.odd_codes({"minFilter": [9987]}), {}, 422),
        (hostile.odd_codes({"magFilter": {"x": 9729}}), {}, 200),  # glTF: no magFilter, the viewer's
        (hostile.odd_codes(path=["rotation"]), {"animation": {"time": 0.5}}, 200),
        (hostile.odd_codes(path={"p": 1}), {"animation": {"time": 0.5}}, 200),
    ],
)  # fmt: skip
def test_odd_gltf_codes_are_answered_not_500(
    glb: bytes, scene: dict[str, Any], status: int
) -> None:
    doc = {
        "image": {"width": 16, "height": 16},
        "textures": [{"material": "baseColor"}],
        "texgens": [{"source": "uv0"}],
        "mesh": {"glb": base64.b64encode(glb).decode()},
        **scene,
    }
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        r = c.post("/v1/render", json=doc)
        assert r.status_code == status, r.text
        if status == 422:
            assert r.headers["content-type"] == "application/problem+json"
            assert "samplers" in r.json()["detail"]


@pytest.mark.parametrize(
    ("extra", "accept", "status"),
    [
        ({"sheet": {"fps": 0.01}}, "image/apng", 422),
        ({"sheet": {"fps": 1e-300}}, "application/json", 422),
        ({"sheet": {"fps": 1000 / 65535}}, "image/apng", 200),
        ({"animation": {"times": [0, 1e6]}}, "image/apng", 200),
        ({"animation": {"times": [0, 1e6]}}, "application/zip", 200),
    ],
)  # fmt: skip
def test_frame_times_beyond_an_animated_png_are_answered(
    extra: dict[str, Any], accept: str, status: int
) -> None:
    from service.bench.frames import walker_glb

    doc: dict[str, Any] = {
        "image": {"width": 16, "height": 16},
        "mesh": {"glb": base64.b64encode(walker_glb()).decode()},
        "animation": {"frames": 2},
        **extra,
    }
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        r = c.post("/v1/render", json=doc, headers={"Accept": accept})
        assert r.status_code == status, r.text[:400]
        if status == 422:
            assert r.json()["errors"][0]["loc"][:2] == ["sheet", "fps"]


# ------------------------------------------------------------------- the GL thread is not held


def test_a_screen_outline_past_its_bound_is_refused_before_it_inks() -> None:
    """A crease angle near 0 marks nearly every edge: at 512 px and width 64 the ink was
    9.5 s of the GL thread; now it is a 422 naming outline.width, the pass's work (marks x
    the square each inks) counted before the draw."""
    doc = {
        "mesh": {"builtin": "knot", "detail": 5},
        "image": {"width": 512, "height": 512},
        "outline": {"method": "screen", "width": 64, "crease_angle": 0.01},
    }
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        t0 = time.perf_counter()
        r = c.post("/v1/render", json=doc)
        took = time.perf_counter() - t0
        assert r.status_code == 422, r.text[:300]
        assert r.json()["errors"][0]["loc"] == ["outline", "width"]
        assert "fragments" in r.json()["detail"]
        # the same outline at a width its marks allow still draws
        ok = {**doc, "outline": {**doc["outline"], "width": 2}}
        assert c.post("/v1/render", json=ok).status_code == 200
    assert took < 10, took


def test_abandoned_jobs_give_their_queue_places_up() -> None:
    """A job whose request timed out waits for a busy GL thread; the next request takes its
    place in the queue instead of a 503 'queue full'."""
    from service.worker import QueueFull, RenderWorker

    worker = RenderWorker(queue_size=2)
    worker._threads = [threading.Thread(target=lambda: None)]  # alive below, never taking jobs
    worker._threads[0].is_alive = lambda: True  # type: ignore[method-assign]
    first, second = worker.submit(lambda r: 1), worker.submit(lambda r: 2)
    with pytest.raises(QueueFull):
        worker.submit(lambda r: 3)
    first.abandoned = True
    third = worker.submit(lambda r: 3)
    assert worker.depth == 2 and third is not None
    second.abandoned = third.abandoned = True
    assert worker._drop_abandoned() == 2 and worker.depth == 0


# ----------------------------------------------------------- decoders: scans, folders, workers


def test_a_jpeg_of_too_many_scans_is_refused_before_decoding() -> None:
    from renderer.errors import SceneError
    from renderer.images import MAX_JPEG_SCANS, check_scans, decode_image

    many = hostile.progressive_jpeg(64, 200)
    t0 = time.perf_counter()
    with pytest.raises(SceneError, match=r"JPEG of \d+ scans; at most 64"):
        decode_image(many, ("textures", 0, "png"), 4096)
    assert time.perf_counter() - t0 < 1.0  # refused from its markers, never decoded
    ordinary = hostile.progressive_jpeg(64, 10)
    check_scans(ordinary, ("x",))  # an encoder's usual progressive script passes
    assert ordinary.count(b"\xff\xda") <= MAX_JPEG_SCANS


def test_a_decode_killed_at_its_timeout_leaves_no_folder(tmp_path: Path) -> None:
    """The parent makes and removes each sandboxed decode's folder: a decoder stopped at the
    request's deadline left its folder, with the whole input, in the (memory-backed) /tmp."""
    from renderer import sandbox
    from renderer.images import decode_image, set_temp_root, temp_root

    was = temp_root()
    set_temp_root(str(tmp_path))
    sandbox.start(1)
    try:
        slow = hostile.progressive_jpeg(4096, 60)
        with (
            budget.scope(budget.Budget(deadline=time.perf_counter() + 0.2)),
            pytest.raises(TimeoutError),
        ):
            decode_image(slow, ("textures", 0, "png"), 4096)
        assert list(tmp_path.glob("toonlit-*")) == []
    finally:
        sandbox.stop()
        set_temp_root(was or "")


def test_folders_of_stopped_processes_are_swept(tmp_path: Path) -> None:
    import os
    import subprocess

    from renderer.images import sweep_folders

    dead = subprocess.run(["true"], check=True)  # a pid that has exited
    del dead
    gone = tmp_path / "toonlit-999999999-abc"
    mine = tmp_path / f"toonlit-{os.getpid()}-def"
    other = tmp_path / "unrelated-1-x"
    for d in (gone, mine, other):
        d.mkdir()
        (d / "in.jpg").write_bytes(b"x" * 100)
    assert sweep_folders(str(tmp_path)) == 1
    assert not gone.exists() and mine.exists() and other.exists()


# ------------------------------------------------------------------------------------ batch


def _batch_dir(tmp_path: Path) -> tuple[Path, Path]:
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    (src / "a.json").write_text(json.dumps(SMALL))
    big = {**SMALL, "image": {"width": 2048, "height": 2048}, "turntable": {"frames": 8}}
    (src / "b.json").write_text(json.dumps(big))
    return src, out


def test_a_scene_that_killed_two_runs_is_recorded_failed_and_the_shard_goes_on(
    tmp_path: Path,
) -> None:
    import os

    from tests.helpers import toonlit

    src, out = _batch_dir(tmp_path)
    (src / "b.json").write_text(json.dumps({**SMALL, "image": {"width": 24, "height": 24}}))
    first = toonlit("batch", str(src), "--out", str(out))
    assert first.returncode == 0, first.stderr
    digest = json.loads((out / "b" / "record.json").read_text())["scene_hash"]
    # as if a run had been killed while rendering b: its "started" mark is left
    mark = {"id": "b", "source": "b.json", "scene_hash": digest, "status": "started"}
    (out / "b" / "record.json").write_text(json.dumps({**mark, "attempts": 1}))
    again = toonlit("batch", str(src), "--out", str(out))
    assert again.returncode == 0, again.stderr
    assert json.loads((out / "b" / "record.json").read_text())["status"] == "done"  # retried
    # killed twice on it: recorded failed, not tried a third time, and a still renders
    (out / "b" / "record.json").write_text(json.dumps({**mark, "attempts": 2}))
    os.remove(out / "a" / "record.json")
    third = toonlit("batch", str(src), "--out", str(out))
    b = json.loads((out / "b" / "record.json").read_text())
    assert b["status"] == "failed" and "2 runs stopped" in b["message"], b
    assert json.loads((out / "a" / "record.json").read_text())["status"] == "done"
    assert third.returncode != 0 or "failed" in third.stdout + third.stderr


def test_a_batch_scene_past_the_process_budget_fails_alone(tmp_path: Path) -> None:
    import os
    import subprocess
    import sys

    src, out = _batch_dir(tmp_path)
    exe = Path(sys.executable).parent / "toonlit"
    r = subprocess.run(
        [str(exe), "batch", str(src), "--out", str(out), "--jobs", "1"],
        capture_output=True, text=True, timeout=300,
        env={**os.environ, "TOONLIT_MEMORY_BYTES": str(64 * MiB)},
    )  # fmt: skip
    a = json.loads((out / "a" / "record.json").read_text())
    b = json.loads((out / "b" / "record.json").read_text())
    assert a["status"] == "done", a
    assert b["status"] == "failed" and "TOONLIT_MEMORY_BYTES" in b["message"], b
    assert r.returncode != 0 or "failed" in r.stdout + r.stderr


def _decode_in(box: Any, data: bytes, owner: str, deadline: float = 30.0) -> tuple[float, str]:
    from renderer.images import decode_file

    t0 = time.perf_counter()
    spent = budget.Budget(deadline=time.perf_counter() + deadline, owner=owner)
    try:
        with budget.scope(spent):
            box.run(decode_file, (data, ".jpg", ("t",), 4096, None, None), loc=("t",), what="d")
        outcome = "ok"
    except Exception as e:
        outcome = f"{type(e).__name__}: {e}"
    return time.perf_counter() - t0, outcome


def test_one_client_cannot_hold_every_decoder() -> None:
    """Two slow JPEGs of one client take one of two decoders at a time; another client's
    small JPEG is decoded beside them, before the first client's second is done (it waited
    58 s in the audit). Observed by order and by the sandbox's own count, not by timings."""
    from renderer.sandbox import Sandbox

    box = Sandbox(workers=2)
    try:
        slow, small = hostile.progressive_jpeg(4096, 72), hostile.progressive_jpeg(64, 10)
        _decode_in(box, small, "warm")
        results: dict[str, tuple[float, str]] = {}
        ended: dict[str, float] = {}
        peak = [0]
        watching = threading.Event()

        def watch() -> None:
            while not watching.is_set():
                peak[0] = max(peak[0], box._in_use.get("A", 0))
                time.sleep(0.002)

        def decode(key: str, data: bytes, owner: str) -> None:
            results[key] = _decode_in(box, data, owner)
            ended[key] = time.perf_counter()

        watcher = threading.Thread(target=watch)
        watcher.start()
        threads = [threading.Thread(target=decode, args=(k, slow, "A")) for k in ("a1", "a2")]
        for t in threads:
            t.start()
        time.sleep(0.2)  # both of A's are in: one decoding, one waiting for A's turn
        decode("b", small, "B")
        for t in threads:
            t.join(60)
        watching.set()
        watcher.join(5)
        assert all(r[1] == "ok" for r in results.values()), results
        assert peak[0] == 1  # A never held both decoders
        assert ended["b"] < max(ended["a1"], ended["a2"]), ended  # B did not wait for A
    finally:
        box.stop()


def test_a_decode_past_its_own_limit_is_a_422_naming_the_setting() -> None:
    from renderer.sandbox import Sandbox

    # the limit well under the decode: 200 scans take some 2 s on an idle machine (72 took
    # 0.7 s idle and 1.3 s under the suite, too near a limit of 0.8 s)
    box = Sandbox(workers=1, task_timeout=0.8)
    try:
        took, outcome = _decode_in(box, hostile.progressive_jpeg(4096, 200), "A")
        assert outcome.startswith("SceneError") and "TOONLIT_DECODE_TIMEOUT" in outcome, outcome
        assert took < 5.0  # the limit, not the decode, ended it
        # the killed decoder replaced: a later decode works (its limit raised, so that the
        # new process's start, about a second on 2 busy cores, is not what is measured)
        box.task_timeout = 30.0
        assert _decode_in(box, hostile.progressive_jpeg(64, 10), "A")[1] == "ok"
    finally:
        box.stop()


def test_decoders_end_with_a_sigkilled_server(serve: Any) -> None:  # noqa: F811
    """Killed while a decoder works (a 64-scan 4096 px JPEG takes it about 1.3 s), the
    server takes its decoder processes along at once, not when their decodes end (they
    outlived it by 30-40 s in the audit)."""
    import os
    import signal

    from tests.test_hostile import _children

    s = serve(decode_workers="2")
    assert _post(s.url, hostile.texture_scene(hostile.progressive_jpeg(64, 10)))[0] == 200
    slow = hostile.texture_scene(hostile.progressive_jpeg(4096, 72))

    def send() -> None:
        with contextlib.suppress(OSError, http.client.HTTPException):  # the server dies
            _post(s.url, slow, timeout=10)

    threading.Thread(target=send, daemon=True).start()
    time.sleep(0.4)  # the decode is under way
    family = _children(s.proc.pid)
    assert family, "no decoder processes"
    os.kill(s.proc.pid, signal.SIGKILL)
    s.proc.wait(10)
    # gone within 3 s (the forkserver sees the server's socket close and its workers die
    # with it: 0.6 s sufficed on an idle machine, 1 s not always under the full suite, whose
    # load also slows the decode); without the binding a decoder worked on for 30-40 s
    alive = family
    for _ in range(30):
        alive = [p for p in family if Path(f"/proc/{p}").exists() and "Z" not in _state(p)]
        if not alive:
            break
        time.sleep(0.1)
    assert not alive, f"decoder processes {alive} outlived the server"


def test_finishes_run_in_the_cpu_pool_after_the_draw(monkeypatch: pytest.MonkeyPatch) -> None:
    """Pixel-art downscale, palette and the silhouette ring ran inside the GL worker's render
    (1.7-13.3 s in the audit), so every other client waited; they run in the CPU pool now, and
    the answer is the same bytes as the command line's in-process render."""
    from renderer import finish
    from schemas.parse import parse_scene
    from service.render import render_document

    where: list[str] = []
    apply = finish.apply

    def spy(*args: Any, **kwargs: Any) -> Any:
        where.append(threading.current_thread().name)
        return apply(*args, **kwargs)

    monkeypatch.setattr(finish, "apply", spy)
    doc = {
        **SMALL,
        "image": {"width": 64, "height": 64, "background": [0, 0, 0, 0]},
        "pixel_art": {"downscale": 4, "palette": 8},
        "outline": {"method": "silhouette", "width": 2},
    }
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        r = c.post("/v1/render", json=doc)
        assert r.status_code == 200, r.text[:300]
    assert where and all(name.startswith("toonlit-cpu") for name in where), where
    where.clear()
    local = render_document(parse_scene(doc))
    assert local.images["final"] == r.content and where  # the same finish, in-process
