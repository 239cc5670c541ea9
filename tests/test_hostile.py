"""Hostile uploads after the new decoders (issue 23): each crafted file is refused with a 4xx
naming its field before it can allocate what it claims, decoders that cannot be interrupted run
in the sandbox, and the server keeps serving."""

from __future__ import annotations

import base64
import io
import json
import os
import random
import signal
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from renderer import budget, gltf, sandbox
from renderer import mesh as meshes
from renderer.errors import LimitError, MeshError, SceneError
from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from tests import hostile_files as hostile
from tests.test_abuse import _post_glb, serve  # noqa: F401  (the fixture)

BUDGET = 256 << 20


def _load(data: bytes, limit: int = BUDGET, **options: Any) -> meshes.Mesh:
    with budget.scope(budget.Budget(limit)):
        return gltf.from_glb(data, limits=meshes.MeshLimits(), options=gltf.GltfOptions(**options))


# ------------------------------------------------------------------------- each file, in-process


def test_a_meshopt_quaternion_filter_needs_its_stride() -> None:
    with pytest.raises(MeshError) as e:
        _load(hostile.meshopt_quaternion_at_stride_4())
    assert e.value.loc[-1] == "byteStride" and "QUATERNION" in e.value.msg


def test_a_draco_header_claiming_more_than_its_accessors_is_refused_before_decoding() -> None:
    for point_cloud in (True, False):
        t0 = time.perf_counter()
        with pytest.raises(MeshError) as e:
            _load(hostile.draco_claiming(60_000_000, point_cloud=point_cloud))
        assert e.value.loc[-1] == "KHR_draco_mesh_compression"
        assert ("point cloud" if point_cloud else "60,000,000 points") in e.value.msg
        assert time.perf_counter() - t0 < 1  # the header, not 13.7 s of decoding


def test_weight_channels_are_bounded_by_their_target() -> None:
    with pytest.raises(MeshError) as e:
        _load(hostile.weight_channels(32, 12_000_000), animation=(0, 0.5))
    assert e.value.loc[-1] == "output" and "2 morph targets" in e.value.msg


def test_inverse_bind_matrices_are_charged_before_they_are_read() -> None:
    with pytest.raises(LimitError) as e:
        _load(hostile.inverse_bind_matrices(12_000_000))
    assert e.value.loc[-1] == "count" and "inverseBindMatrices" in e.value.msg
    assert "TOONLIT_REQUEST_MEMORY_BYTES" in e.value.msg


def test_a_thousand_morph_targets_pass_the_budget_and_stop() -> None:
    data = hostile.morph_targets_over_meshopt(99_999, 1000)
    assert len(data) < 64_000
    t0 = time.perf_counter()
    with pytest.raises(LimitError, match="morph target POSITION"):
        _load(data)
    assert time.perf_counter() - t0 < 5


def test_morph_targets_stop_at_the_deadline() -> None:
    data = hostile.morph_targets_over_meshopt(99_999, 1000)
    t0 = time.perf_counter()
    with (
        budget.scope(budget.Budget(None, time.perf_counter() + 0.05)),
        pytest.raises(TimeoutError),
    ):
        gltf.from_glb(data, limits=meshes.MeshLimits())
    assert time.perf_counter() - t0 < 1


def test_one_source_behind_many_image_entries_is_decoded_once() -> None:
    data = hostile.one_image_many_entries(16, 1024)
    document = parse_scene(
        {
            "mesh": {"glb": base64.b64encode(data).decode()},
            "image": {"width": 16, "height": 16},
            "textures": [{"material": "baseColor"}],
            "texgens": [{"source": "uv0"}],
        }
    )
    # 16 decodes and uploads would be 128 MiB; one of each is 8 MiB: a budget of 12 MiB (and
    # the accessors) holds them
    with budget.scope(budget.Budget(12 << 20)) as spent:
        scene = to_render_scene(document)
    assert spent.used < 12 << 20
    textures = {id(b.textures[0]) for b in scene.batches}
    assert len(scene.batches) == 16 and len(textures) == 1  # one upload too
    with budget.scope(budget.Budget(2 << 20)), pytest.raises(LimitError) as e:
        to_render_scene(document)
    assert e.value.loc == ("textures", 0, "material")


def _draco_twin() -> tuple[bytes, dict[str, Any]]:
    from tests.test_gltf_compression import _draco_doc, _draco_ids, _draco_stream, _twin_source

    pos, nor, idx = _twin_source()
    stream = _draco_stream(pos, nor, idx)
    doc = _draco_doc(stream, pos.shape[0], idx.size)
    ext = doc["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]
    ext["attributes"] = _draco_ids(stream)
    return stream, doc


def test_draco_attributes_that_disagree_with_their_accessors_are_422() -> None:
    _, doc = _draco_twin()
    ids = doc["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]
    normal_count = doc["accessors"][1]["count"]
    wrong = json.loads(json.dumps(doc))
    wrong["accessors"][1]["count"] = normal_count + 1  # NORMAL: one more than decoded
    with pytest.raises(MeshError, match=r"decodes .* values for NORMAL"):
        gltf.from_gltf(wrong, limits=meshes.MeshLimits())
    flat = json.loads(json.dumps(doc))  # POSITION mapped to a 2-component accessor
    flat["accessors"][0]["type"] = "VEC2"
    with pytest.raises(MeshError, match="POSITION must be VEC3"):
        gltf.from_gltf(flat, limits=meshes.MeshLimits())
    assert ids["attributes"]  # the twin itself loads
    assert gltf.from_gltf(doc, limits=meshes.MeshLimits()).vertex_count == normal_count


def _mutations(data: bytes, seed: int, count: int, keep: int = 0) -> list[bytes]:
    """Seeded byte flips, truncations and splices of `data` past its first `keep` bytes."""
    rng = random.Random(seed)
    out = []
    for _ in range(count):
        b = bytearray(data)
        kind = rng.randrange(3)
        if kind == 0:
            for _ in range(rng.randint(1, 8)):
                b[rng.randrange(keep, len(b))] = rng.randrange(256)
        elif kind == 1:
            del b[rng.randrange(keep, len(b)) :]
        else:
            at = rng.randrange(keep, len(b))
            b[at:at] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 16)))
        out.append(bytes(b))
    return out


FUZZ = int(os.environ.get("TOONLIT_FUZZ", "150"))


def test_mutated_draco_and_meshopt_streams_never_crash_nor_run_long() -> None:
    """Seeded mutations of a real Draco stream and a real meshopt stream: each loads or is a
    SceneError (a 4xx), none takes 10 s. The Draco decodes run in the sandbox, as in the
    service, so a native crash would be a DecoderCrashed, not the test runner's death.
    TOONLIT_FUZZ sets the count of each (150 by default)."""
    stream, doc = _draco_twin()
    view = doc["bufferViews"][0]
    blob = base64.b64decode(doc["buffers"][0]["uri"].split(",", 1)[1])
    draco_at = view.get("byteOffset", 0)
    box = sandbox.start(1)
    outcomes: dict[str, int] = {}
    try:
        for k, mutated in enumerate(_mutations(stream, 23, FUZZ, keep=5)):
            d = json.loads(json.dumps(doc))
            new_blob = blob[:draco_at] + mutated
            d["bufferViews"][0]["byteLength"] = len(mutated)
            d["buffers"][0] = {
                "byteLength": len(new_blob),
                "uri": "data:application/octet-stream;base64,"
                + base64.b64encode(new_blob).decode(),
            }
            outcomes[_outcome(lambda d=d: gltf.from_gltf(d, limits=meshes.MeshLimits()), k)] = 1
        encoded, n = _meshopt_sphere()
        assert _load(_meshopt_glb(encoded, n)).vertex_count == n
        for k, mutated in enumerate(_mutations(encoded, 24, FUZZ, keep=1)):
            outcomes[_outcome(lambda m=mutated: _load(_meshopt_glb(m, n)), k)] = 1
        quat = hostile.meshopt_quaternion_at_stride_4()
        outcomes[_outcome(lambda: _load(quat), -1)] = 1
    finally:
        sandbox.stop()
    assert box.timeouts == 0
    assert "error" in outcomes  # the mutations did reach the checks


def _outcome(fn: Any, k: int) -> str:
    t0 = time.perf_counter()
    try:
        with budget.scope(budget.Budget(BUDGET, time.perf_counter() + 10)):
            fn()
        result = "loaded"
    except SceneError:
        result = "error"
    assert time.perf_counter() - t0 < 10, f"mutation {k} took over 10 s"
    return result


def _meshopt_sphere() -> tuple[bytes, int]:
    """A real meshopt vertex stream: a sphere's positions, and their count."""
    import meshoptimizer

    from renderer import builtins

    pos = builtins.builtin("sphere", 1).positions.astype(np.float32)
    return bytes(meshoptimizer.encode_vertex_buffer(pos, pos.shape[0], 12)), pos.shape[0]


def _meshopt_glb(encoded: bytes, n: int) -> bytes:
    """A GLB of n points whose POSITION is the meshopt stream `encoded`."""
    from tests.gltf_builder import Builder

    b = Builder()
    src = hostile.meshopt_view(b, np.zeros((n, 3), np.float32), encoded)
    b.doc["accessors"].append(
        {"bufferView": src, "componentType": 5126, "count": n, "type": "VEC3"}
    )
    b.mesh([{"attributes": {"POSITION": 0}, "mode": 0}])
    return b.glb()


def test_a_crashing_decoder_costs_its_request_only() -> None:
    """A decoder's process killed on purpose mid-decode: the call is a DecoderCrashed (422)
    naming its field, and the next decode works in a fresh process."""
    jpeg = hostile.progressive_jpeg(4096, 72)  # 64 scans (the most decoded): about 1.3 s
    box = sandbox.start(1)
    try:
        pids = _children(os.getpid())

        def kill_the_decoder() -> None:
            deadline = time.time() + 20
            while time.time() < deadline:
                for pid in _children(os.getpid()) - pids:
                    # a worker, forked by the forkserver (our child): never the forkserver
                    # ... and one decoding: it has spent CPU time on this image
                    if _parent(pid) != os.getpid() and _cpu_seconds(pid) > 0.3:
                        os.kill(pid, signal.SIGSEGV)
                        return
                time.sleep(0.05)

        killer = threading.Thread(target=kill_the_decoder)
        killer.start()
        from renderer.images import decode_image

        with pytest.raises(sandbox.DecoderCrashed) as e:
            decode_image(jpeg, ("textures", 0, "png"))
        killer.join()
        assert e.value.loc == ("textures", 0, "png") and "crashed" in e.value.msg
        assert box.crashes == 1
        small = hostile.progressive_jpeg(64, 4)
        assert decode_image(small, ("textures", 0, "png")).shape == (64, 64, 4)
    finally:
        sandbox.stop()


def test_a_worker_that_dies_between_tasks_does_not_break_the_sandbox() -> None:
    """pebble gives a pool up when a worker dies holding no task (the OOM killer's choice,
    say): the sandbox starts a fresh pool and the next decode works."""
    from renderer.images import decode_image

    jpeg = hostile.progressive_jpeg(64, 4)
    box = sandbox.start(1)
    try:
        assert decode_image(jpeg, ("textures", 0, "png")).shape == (64, 64, 4)
        workers = [p for p in _children(os.getpid()) if _parent(p) != os.getpid()]
        assert workers
        for pid in workers:
            os.kill(pid, signal.SIGKILL)
        time.sleep(0.5)
        again = hostile.progressive_jpeg(64, 5)  # another source: not from the budget's cache
        assert decode_image(again, ("textures", 0, "png")).shape == (64, 64, 4)
        assert box.renewed == 1  # the broken pool was replaced
    finally:
        sandbox.stop()


def _children(pid: int) -> set[int]:
    """Every descendant of `pid` (from /proc)."""
    parent: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            parent[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    out: set[int] = set()
    frontier = {pid}
    while frontier:
        frontier = {c for c, p in parent.items() if p in frontier} - out
        out |= frontier
    return out


def _cpu_seconds(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def _parent(pid: int) -> int:
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except OSError:
        return 0


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return ""


# ------------------------------------------------------------- against a real `toonlit serve`


def _post_json(url: str, scene: dict[str, Any], timeout: float = 120) -> tuple[int, bytes]:
    """conftest.post_scene's answer as (status, body), a refusal included."""
    from tests.conftest import post_scene

    try:
        return 200, post_scene(url, scene, timeout)[0]
    except urllib.error.HTTPError as e:
        return int(e.code), e.read()


def _healthz_ms(url: str) -> float:
    t0 = time.perf_counter()
    with urllib.request.urlopen(url + "/healthz", timeout=30) as r:
        r.read()
    return (time.perf_counter() - t0) * 1e3


def _reset_peak(pid: int) -> None:
    Path(f"/proc/{pid}/clear_refs").write_text("5")  # VmHWM back to the current RSS


def _rss(pid: int, field: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) * 1024
    raise AssertionError(field)


class Probe:
    """/healthz polled every 100 ms from a thread while a hostile request runs."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.worst = 0.0
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._run)

    def _run(self) -> None:
        while not self.done.is_set():
            self.worst = max(self.worst, _healthz_ms(self.url))
            time.sleep(0.1)

    def __enter__(self) -> Probe:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.done.set()
        self.thread.join(30)


def test_hostile_uploads_against_the_server(serve: Any) -> None:  # noqa: F811
    """Each case through HTTP: its status, /healthz within 1 s meanwhile, and the server's
    peak RSS within the request budget."""
    s = serve(request_memory_bytes=str(BUDGET), render_timeout="4", decode_workers="2")
    pid = s.proc.pid
    small = {"mesh": {"builtin": "cube"}, "image": {"width": 16, "height": 16}}
    assert _post_json(s.url, small)[0] == 200  # warm: the GL context and the programs
    cases: list[tuple[str, Any, int]] = [
        ("meshopt QUATERNION at stride 4", hostile.meshopt_quaternion_at_stride_4(), 422),
        ("Draco point cloud of 60M", hostile.draco_claiming(60_000_000, point_cloud=True), 422),
        ("Draco mesh of 60M", hostile.draco_claiming(60_000_000, point_cloud=False), 422),
        ("32 weight channels of 12M", hostile.weight_channels(32, 12_000_000), 422),
        ("12M inverse bind matrices", hostile.inverse_bind_matrices(12_000_000), 413),
        ("1,000 morph targets", hostile.morph_targets_over_meshopt(99_999, 1000), 413),
    ]
    for name, data, status in cases:
        _reset_peak(pid)
        before = _rss(pid, "VmRSS")
        scene: dict[str, Any] = {"image": {"width": 16, "height": 16}}
        if "weight" in name:
            scene["animation"] = {"time": 0.5}
        with Probe(s.url) as probe:
            got = _post_glb(s.url, data, scene)
        peak = _rss(pid, "VmHWM") - before
        assert got == status, name
        assert probe.worst < 1000, f"{name}: /healthz took {probe.worst:.0f} ms"
        assert peak < BUDGET, f"{name}: the server grew by {peak >> 20} MiB"
    # 16 image entries of one 4096x4096 WebP: decoded once (64 MiB), uploaded once
    _reset_peak(pid)
    before = _rss(pid, "VmRSS")
    fan = {
        "image": {"width": 16, "height": 16},
        "textures": [{"material": "baseColor"}],
        "texgens": [{"source": "uv0"}],
    }
    with Probe(s.url) as probe:
        assert _post_glb(s.url, hostile.one_image_many_entries(16, 4096), fan) == 200
    peak = _rss(pid, "VmHWM") - before
    assert probe.worst < 1000 and peak < BUDGET, (probe.worst, peak >> 20)
    # frames x pixels past the budget: a 413 naming the turntable, before any decode
    status, body = _post_json(
        s.url,
        {**small, "image": {"width": 2048, "height": 2048}, "turntable": {"frames": 64}},
    )
    assert status == 413 and "turntable" in json.loads(body)["detail"]


def test_a_progressive_jpeg_cannot_freeze_the_server(serve: Any) -> None:  # noqa: F811
    """1,000 scans of a 4096x4096 JPEG (131 KB; 24 s to decode here) are refused at once, a
    422 naming the field (renderer.images.MAX_JPEG_SCANS). A decode slower than its request's
    time (64 scans, 1.3 s here, under a 0.5 s render timeout): the render times out at its
    deadline, /healthz answers within 1 s meanwhile, the decoder is stopped with its request,
    and a small render right after is quick. Then SIGTERM during such a decode exits within the
    grace."""
    s = serve(render_timeout="0.5", shutdown_grace="2", decode_workers="2")
    small = {"mesh": {"builtin": "cube"}, "image": {"width": 16, "height": 16}}
    # warm (the first render compiles its programs, past so short a timeout), then quick
    assert 200 in [_post_json(s.url, small)[0] for _ in range(5)]
    assert _post_json(s.url, small)[0] == 200
    t0 = time.perf_counter()
    status, body = _post_json(s.url, hostile.texture_scene(hostile.progressive_jpeg(4096, 1000)))
    assert status == 422 and b"scans" in body and time.perf_counter() - t0 < 2
    jpeg = hostile.progressive_jpeg(4096, 72)  # 64 scans: the most decoded
    statuses: list[int] = []
    with Probe(s.url) as probe:
        t0 = time.perf_counter()
        threads = [
            threading.Thread(
                target=lambda: statuses.append(_post_json(s.url, hostile.texture_scene(jpeg))[0])
            )
            for _ in range(4)
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        took = time.perf_counter() - t0
    assert statuses == [503] * 4
    assert took < 8, f"four hostile JPEGs held their requests {took:.1f} s"
    assert probe.worst < 1000, f"/healthz took {probe.worst:.0f} ms"
    t0 = time.perf_counter()
    after = _post_json(s.url, small)
    assert after[0] == 200, after[1][:300]
    assert time.perf_counter() - t0 < 2
    # SIGTERM while a decode runs: the decode is stopped, the process exits 0 in the grace
    late = threading.Thread(target=lambda: _post_json(s.url, hostile.texture_scene(jpeg), 30))
    late.start()
    time.sleep(1.0)
    t0 = time.perf_counter()
    assert s.stop() == 0
    # the 2 s grace, then the decode stopped and the process torn down: seconds, where the
    # audit measured 91.8 s with a 10 s grace (Kubernetes kills at 30)
    assert time.perf_counter() - t0 < 2 + 6
    late.join(30)


def test_a_full_temporary_folder_is_a_507(tmp_path: Path) -> None:
    """TOONLIT_TMPDIR on a 16 KiB file system (a tmpfs mounted for the test): an image too
    large for it is a 507 problem, in-process (a small PNG) and in the sandbox (a JPEG)."""
    import subprocess

    from fastapi.testclient import TestClient
    from PIL import Image

    from service.http.app import create_app
    from service.settings import Settings

    tiny = tmp_path / "tiny"
    tiny.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16k", "tmpfs", str(tiny)], check=True)
    try:
        noise = np.random.default_rng(0).integers(0, 255, (128, 128, 4), dtype=np.uint8)
        png, jpeg = io.BytesIO(), io.BytesIO()
        Image.fromarray(noise, "RGBA").save(png, "PNG")
        Image.fromarray(noise[:, :, :3], "RGB").save(jpeg, "JPEG", quality=100)
        settings = Settings(tmpdir=str(tiny))
        with TestClient(create_app(settings), base_url="http://localhost") as c:
            for image in (png.getvalue(), jpeg.getvalue()):
                assert len(image) > 16 << 10
                r = c.post("/v1/render", json=hostile.texture_scene(image))
                assert r.status_code == 507, r.text
                assert r.headers["content-type"] == "application/problem+json"
                assert str(tiny) in r.json()["detail"]
            # the folder is left as it was, and a render without images still works
            assert list(tiny.iterdir()) == []
            assert c.post("/v1/render", json={"mesh": {"builtin": "cube"}}).status_code == 200
    finally:
        subprocess.run(["umount", str(tiny)], check=True)
