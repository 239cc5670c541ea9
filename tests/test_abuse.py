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


def _meshed_nodes(n: int) -> bytes:
    """n nodes sharing one small mesh: a 0.3 MB file that takes seconds to place."""
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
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
        gltf.from_glb(b.glb(), limits=meshes.MeshLimits())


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
    t0 = time.perf_counter()
    with pytest.raises(TimeoutError):
        gltf.from_glb(data, limits=meshes.MeshLimits(deadline=time.perf_counter() + 0.2))
    assert time.perf_counter() - t0 < 1.5  # placing all of it takes several seconds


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
    hostile = _meshed_nodes(15_000)  # within the limits: seconds of placing each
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
