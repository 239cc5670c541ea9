"""The service under abuse, against a real `toonlit serve` where sockets and timing matter:
work per request is bounded before it starts and stops at the request's deadline."""

from __future__ import annotations

import json
import threading
import time
import urllib.error
import urllib.request
from typing import Any

import pytest

from renderer import gltf
from renderer import mesh as meshes
from renderer.errors import LimitError
from tests.gltf_builder import TRI, Builder


def _meshed_nodes(n: int, primitives: int = 1) -> bytes:
    """n nodes sharing one small mesh: a 0.3 MB file with as many placements (times the
    mesh's primitives)."""
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}] * primitives)
    b.doc["nodes"] += [{"mesh": 0} for _ in range(n)]
    b.doc["scenes"][0]["nodes"] += list(range(1, n + 1))
    return b.glb()


def _empty_nodes(n: int) -> bytes:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    b.doc["nodes"] += [{} for _ in range(n)]
    b.doc["scenes"][0]["nodes"] += list(range(1, n + 1))
    return b.glb()


def test_node_and_primitive_counts_are_refused_before_any_traversal() -> None:
    t0 = time.perf_counter()
    with pytest.raises(LimitError, match="TOONLIT_MAX_GLTF_NODES"):
        gltf.from_glb(_empty_nodes(1_000_000), limits=meshes.MeshLimits())
    assert time.perf_counter() - t0 < 3  # the count alone: no walk over a million nodes
    b = Builder()
    acc = b.accessor(TRI)
    b.mesh([{"attributes": {"POSITION": acc}}] * 30_000)
    with pytest.raises(LimitError, match="TOONLIT_MAX_GLTF_PRIMITIVES"):
        # a lower limit than the default 100,000 keeps the file small; the check is the same
        gltf.from_glb(b.glb(), limits=meshes.MeshLimits(max_primitives=20_000))


def test_instances_count_towards_the_primitive_limit() -> None:
    import numpy as np

    b = Builder()
    t = b.accessor(np.zeros((600, 3), np.float32))
    b.mesh(
        [{"attributes": {"POSITION": b.accessor(TRI)}}] * 2,
        node={"extensions": {"EXT_mesh_gpu_instancing": {"attributes": {"TRANSLATION": t}}}},
    )
    with pytest.raises(LimitError, match="TOONLIT_MAX_GLTF_PRIMITIVES"):
        gltf.from_glb(b.glb(), limits=meshes.MeshLimits(max_primitives=1_000))
    assert gltf.from_glb(b.glb(), limits=meshes.MeshLimits()).vertex_count == 3 * 1_200


def test_loading_stops_at_the_deadline() -> None:
    data = _meshed_nodes(15_000)
    limits = meshes.MeshLimits()
    t0 = time.perf_counter()
    whole = gltf.from_glb(data, limits=limits)
    took = time.perf_counter() - t0
    assert whole.vertex_count == 3 * 15_001
    t0 = time.perf_counter()
    with pytest.raises(TimeoutError):
        # a deadline well inside the time placing it whole takes (about 0.2 s here)
        gltf.from_glb(data, limits=meshes.MeshLimits(deadline=time.perf_counter() + took / 10))
    assert time.perf_counter() - t0 < took + 1.0


def _post_glb(url: str, glb: bytes, scene: dict[str, Any], timeout: float = 120) -> int:
    boundary = "toonlitabuse"
    body = (
        (
            f'--{boundary}\r\nContent-Disposition: form-data; name="scene"\r\n'
            "Content-Type: application/json\r\n\r\n"
            + json.dumps(scene)
            + f'\r\n--{boundary}\r\nContent-Disposition: form-data; name="mesh"; filename="m.glb"\r\n'
            "Content-Type: model/gltf-binary\r\n\r\n"
        ).encode()
        + glb
        + f"\r\n--{boundary}--\r\n".encode()
    )
    req = urllib.request.Request(
        url + "/v1/render",
        data=body,
        headers={"Content-Type": f"multipart/form-data; boundary={boundary}"},
        method="POST",
    )
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            r.read()
            return int(r.status)
    except urllib.error.HTTPError as e:
        return int(e.code)


def test_a_small_render_answers_while_two_hostile_uploads_decode(live_server: str) -> None:
    hostile = _meshed_nodes(49_999, primitives=2)  # within the limits: a second of placing each
    scene = {"image": {"width": 16, "height": 16}}
    statuses: list[int] = []
    threads = [
        threading.Thread(target=lambda: statuses.append(_post_glb(live_server, hostile, scene)))
        for _ in range(2)
    ]
    for t in threads:
        t.start()
    time.sleep(0.5)  # both are decoding now
    small = json.dumps({"mesh": {"builtin": "cube"}, "image": {"width": 32, "height": 32}})
    req = urllib.request.Request(
        live_server + "/v1/render",
        data=small.encode(),
        headers={"Content-Type": "application/json"},
        method="POST",
    )
    t0 = time.perf_counter()
    with urllib.request.urlopen(req, timeout=60) as r:
        assert r.status == 200 and r.read().startswith(b"\x89PNG")
    small_s = time.perf_counter() - t0
    busy = any(t.is_alive() for t in threads)
    for t in threads:
        t.join(120)
    assert busy, "the hostile uploads finished before the small render was measured"
    assert small_s < 2.0, f"the small render took {small_s:.2f} s beside two hostile uploads"
    assert statuses == [200, 200]


def test_a_million_empty_nodes_is_a_413_at_once(live_server: str) -> None:
    t0 = time.perf_counter()
    status = _post_glb(live_server, _empty_nodes(1_000_000), {"image": {"width": 8, "height": 8}})
    assert status == 413
    assert time.perf_counter() - t0 < 10  # parsing 12 MB of JSON, not a minute of walking


# ------------------------------------------------------------------ sockets, timeouts, signals


class Serve:
    """A `toonlit serve` of its own, with settings in its environment."""

    def __init__(self, tmp_path: Any, **env: str) -> None:
        import os
        import subprocess

        from service.readiness import free_port, wait_ready
        from tests.conftest import ROOT, TOONLIT

        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log_path = tmp_path / f"serve-{self.port}.log"
        self.log = self.log_path.open("wb")
        self.proc = subprocess.Popen(
            [TOONLIT, "serve", "--host", "127.0.0.1", "--port", str(self.port)],
            cwd=ROOT,
            stdout=self.log,
            stderr=subprocess.STDOUT,
            env={**os.environ, **{f"TOONLIT_{k.upper()}": v for k, v in env.items()}},
        )
        if wait_ready(self.url, self.proc, timeout=60) is None:
            pytest.fail(f"toonlit serve did not start: {self.log_path.read_text()}")

    def connect(self) -> Any:
        import socket

        return socket.create_connection(("127.0.0.1", self.port), timeout=30)

    def metrics(self) -> str:
        with urllib.request.urlopen(self.url + "/metrics", timeout=10) as r:
            return str(r.read().decode())

    def stop(self) -> int:
        import signal

        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return int(self.proc.wait(60))
        finally:
            self.log.close()


@pytest.fixture
def serve(tmp_path: Any) -> Any:
    made: list[Serve] = []

    def start(**env: str) -> Serve:
        made.append(Serve(tmp_path, **env))
        return made[-1]

    yield start
    for s in made:
        if s.proc.poll() is None:
            s.proc.kill()
            s.proc.wait(20)
        s.log.close()


def _closed(sock: Any, within: float) -> tuple[bool, bytes]:
    """Whether the peer closes the socket within `within` seconds, and what it sent."""
    sock.settimeout(within)
    got = b""
    try:
        while True:
            data = sock.recv(65536)
            if not data:
                return True, got
            got += data
    except TimeoutError:
        return False, got
    except ConnectionResetError:
        return True, got


def test_urllib_reads_its_413(serve: Any) -> None:
    s = serve(body_limit=str(1 << 20))
    req = urllib.request.Request(
        s.url + "/v1/render",
        data=b"{" + b" " * (5 << 20) + b"}",
        headers={"Content-Type": "application/json"},
        method="POST",
    )
    with pytest.raises(urllib.error.HTTPError) as exc:
        urllib.request.urlopen(req, timeout=30)
    assert exc.value.code == 413
    assert json.loads(exc.value.read())["title"] == "Body too large"
    assert s.stop() == 0


def test_slow_headers_get_a_408_and_the_connection_closes(serve: Any) -> None:
    s = serve(header_timeout="1")
    socks = [s.connect() for _ in range(20)]
    for k, sock in enumerate(socks):
        sock.sendall(b"POST /v1/render HTTP/1.1\r\nHost: localhost\r\n" if k % 2 else b"GE")
    t0 = time.perf_counter()
    results = [_closed(sock, 5.0) for sock in socks]
    assert all(closed for closed, _ in results)
    assert time.perf_counter() - t0 < 5
    for sock in socks:
        sock.close()
    assert all(b"408 Request Timeout" in got for _, got in results), results
    with s.connect() as idle:  # a connection that never sends a byte
        closed, _ = _closed(idle, 4.0)
    assert closed


def test_a_stalled_body_gets_a_408(serve: Any) -> None:
    s = serve(body_timeout="1")
    sock = s.connect()
    sock.sendall(
        b"POST /v1/render HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
        b'Content-Length: 1000\r\n\r\n{"mesh":'
    )
    closed, got = _closed(sock, 6.0)
    sock.close()
    assert b"HTTP/1.1 408" in got and b"TOONLIT_BODY_TIMEOUT" in got
    assert closed


def test_keep_alive_is_re_armed_after_an_early_413(serve: Any) -> None:
    s = serve(body_limit="1000", keep_alive_timeout="1")
    sock = s.connect()
    body = b"x" * 5000
    sock.sendall(
        b"POST /v1/render HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
        + f"Content-Length: {len(body)}\r\n\r\n".encode()
        + body
    )
    closed, got = _closed(sock, 5.0)
    sock.close()
    assert got.startswith(b"HTTP/1.1 413")
    assert closed  # the idle connection went after the keep-alive timeout


def test_a_refused_body_that_stops_coming_is_answered_and_closed(serve: Any) -> None:
    s = serve(body_limit="1000", keep_alive_timeout="1")
    sock = s.connect()
    sock.sendall(
        b"POST /v1/render HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
        b"Content-Length: 5000\r\n\r\n" + b"x" * 10
    )
    closed, got = _closed(sock, 10.0)  # the drain gives up after 5 s
    sock.close()
    assert got.startswith(b"HTTP/1.1 413") and closed


def test_a_client_abort_is_a_499_not_a_500(serve: Any) -> None:
    s = serve()
    sock = s.connect()
    sock.sendall(
        b"POST /v1/render HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
        b'Content-Length: 100000\r\n\r\n{"mesh": '
    )
    time.sleep(0.3)
    sock.close()
    time.sleep(0.5)
    text = s.metrics()
    assert 'status="499"' in text
    assert 'status="500"' not in text
    assert s.stop() == 0
    log = s.log_path.read_text()
    assert "internal error" not in log and "Traceback" not in log


def test_sigterm_drains_a_trickling_client_and_exits_0(serve: Any) -> None:
    import signal

    s = serve(shutdown_grace="2", body_timeout="60")
    sock = s.connect()
    sock.sendall(
        b"POST /v1/render HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\n"
        b"Content-Length: 100000\r\n\r\n{"
    )
    time.sleep(0.3)
    t0 = time.perf_counter()
    s.proc.send_signal(signal.SIGTERM)
    stop = threading.Event()

    def trickle() -> None:
        while not stop.is_set():
            try:
                sock.sendall(b" ")
            except OSError:
                return
            time.sleep(0.2)

    threading.Thread(target=trickle, daemon=True).start()
    try:
        code = s.proc.wait(30)
    finally:
        stop.set()
        sock.close()
    assert code == 0
    assert time.perf_counter() - t0 < 10  # the 2 s grace, then the in-flight request is dropped


def test_json_access_log_lines_carry_the_request_id(serve: Any) -> None:
    s = serve()
    for given in ("job-42.frame:7", "not a plain token!"):
        req = urllib.request.Request(
            s.url + "/v1/render",
            data=json.dumps(
                {"mesh": {"builtin": "cube"}, "image": {"width": 8, "height": 8}}
            ).encode(),
            headers={"Content-Type": "application/json", "X-Request-ID": given},
            method="POST",
        )
        with urllib.request.urlopen(req, timeout=30) as r:
            echoed = r.headers["X-Request-ID"]
        if given == "job-42.frame:7":
            assert echoed == given
        else:
            assert echoed != given and len(echoed) == 32  # a fresh id in place of junk
    assert s.stop() == 0
    lines = [json.loads(x) for x in s.log_path.read_text().splitlines() if x.startswith("{")]
    renders = [x for x in lines if x["path"] == "/v1/render"]
    assert len(renders) == 2 and renders[0]["request_id"] == "job-42.frame:7"
    assert all(x["status"] == 200 and x["method"] == "POST" and x["ms"] > 0 for x in renders)


def test_accessor_counts_are_refused_before_reading() -> None:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    b.doc["accessors"] += [dict(b.doc["accessors"][0]) for _ in range(2_000)]
    with pytest.raises(LimitError, match="TOONLIT_MAX_GLTF_ACCESSORS"):
        gltf.from_glb(b.glb(), limits=meshes.MeshLimits(max_accessors=1_000))
    assert gltf.from_glb(b.glb(), limits=meshes.MeshLimits()).vertex_count == 3
