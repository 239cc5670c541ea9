"""The HTTP service through the real app (TestClient as a context manager, real GL worker)."""

from __future__ import annotations

import base64
import io
import json
import sys
import threading
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from fastapi.testclient import TestClient

from service.http.app import create_app
from service.settings import Settings, env_name
from tests.conftest import ROOT
from tests.gltf_builder import TRI, Builder
from tests.helpers import PNG_MAGIC, SMALL, post


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    settings = Settings(
        body_limit=2_000_000,
        max_vertices=200_000,
        max_triangles=400_000,
        max_pixels=1024 * 1024,
        queue_size=64,
    )
    with TestClient(create_app(settings), base_url="http://localhost") as c:
        yield c


def test_png_is_the_default_answer(client: TestClient) -> None:
    r = post(client, SMALL)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "image/png"
    assert r.content.startswith(PNG_MAGIC)
    stages = [s.split(";")[0].strip() for s in r.headers["server-timing"].split(",")]
    assert stages == ["decode", "lighting", "raster", "readback", "encode"]
    assert all("dur=" in s for s in r.headers["server-timing"].split(","))


def test_png_answer_draws_only_the_final_image(client: TestClient) -> None:
    """The PNG answer holds the final image alone, so the other images and the dump are
    neither drawn nor captured; the image is the JSON answer's final, byte for byte."""
    scene = {
        **SMALL,
        "outputs": {"images": ["color1", "texcoord0"], "vertices": True, "vertex_detail": True},
    }
    cache = client.app.state.worker.renderer.cache  # type: ignore[attr-defined]

    def programs_used(accept: str | None) -> tuple[Any, list[Any]]:
        n = cache.stats.hits + cache.stats.misses
        r = post(client, scene, accept)
        assert r.status_code == 200, r.text
        used = cache.stats.hits + cache.stats.misses - n
        return r, list(cache.programs)[-used:]  # the programs it used, most recent last

    png, used = programs_used(None)
    assert [key.images for key, _ in used] == [("final",)]  # one draw, no capture
    answer, used = programs_used("application/json")
    assert [(key.images, host) for key, host in used] == [
        ((), "capture"),
        (("color1", "texcoord0"), "draw"),
    ]
    assert set(answer.json()["images"]) == {"color1", "texcoord0"} and answer.json()["vertices"]
    full = post(client, {**scene, "outputs": {"images": ["final", "color1"]}}, "application/json")
    assert base64.b64decode(full.json()["images"]["final"]) == png.content


def test_json_answer(client: TestClient) -> None:
    body = {**SMALL, "outputs": {"images": ["final", "color1", "texcoord0"], "vertex_detail": True}}
    r = post(client, body, "application/json")
    assert r.status_code == 200
    data = r.json()
    assert set(data["images"]) == {"final", "color1", "texcoord0"}
    assert base64.b64decode(data["images"]["final"]).startswith(PNG_MAGIC)
    assert data["vertices"]["count"] == 162 and "detail" in data["vertices"]
    assert json.loads(data["shader_key"])["accuracy"] == "hardware"
    assert set(data["timings_ms"]) == {"decode", "lighting", "raster", "readback", "encode"}
    assert "server-timing" in r.headers


def test_zip_answer(client: TestClient) -> None:
    body = {**SMALL, "outputs": {"images": ["final", "color1"]}}
    r = post(client, body, "application/zip")
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    z = zipfile.ZipFile(io.BytesIO(r.content))
    assert sorted(z.namelist()) == [
        "camera.json",
        "color1.png",
        "final.png",
        "scene.json",
        "vertices.json",
        "vertices.npz",
    ]
    scene = json.loads(z.read("scene.json"))
    assert scene["accuracy"] == "hardware" and scene["image"]["background"] == [
        0,
        0,
        0,
        0,
    ]  # defaults filled
    npz = np.load(io.BytesIO(z.read("vertices.npz")))
    vertices = json.loads(z.read("vertices.json"))
    assert npz["color1"].tolist() == vertices["color1"]
    assert npz["texcoords_0"].shape == (162, 2)
    again = post(client, body, "application/zip")
    assert again.content == r.content  # same scene, same bytes


@pytest.mark.parametrize(
    ("accept", "media"),
    [
        ("*/*", "image/png"),
        ("image/*", "image/png"),
        ("application/json;q=0.5, application/zip", "application/zip"),
        ("text/html, application/json", "application/json"),
    ],
)
def test_accept_negotiation(client: TestClient, accept: str, media: str) -> None:
    assert post(client, SMALL, accept).headers["content-type"].startswith(media)


def test_multipart_with_a_glb(client: TestClient, assets: Path) -> None:
    scene = {
        "image": {"width": 96, "height": 96},
        "texgens": [{"source": "uv0"}],
        "textures": [{"mesh_image": 0}],
    }
    files = {
        "scene": (None, json.dumps(scene), "application/json"),
        "mesh": ("Duck.glb", (assets / "Duck.glb").read_bytes(), "model/gltf-binary"),
    }
    r = client.post("/v1/render", files=files, headers={"Accept": "application/json"})
    assert r.status_code == 200, r.text
    assert r.json()["vertices"]["count"] == 2399


def test_shader_endpoint(client: TestClient) -> None:
    r = client.post("/v1/shader", json=SMALL)
    assert r.status_code == 200
    data = r.json()
    assert json.loads(data["shader_key"]) == data["key"]
    assert "#version 330 core" in data["vertex"] and "sample0" in data["fragment"]
    assert data["varyings"][:2] == ["v_position", "v_normal"]


def test_stage_presets_endpoint_gives_each_presets_ops(client: TestClient) -> None:
    presets = client.get("/v1/stage-presets").json()
    assert set(presets) == {"modulate", "replace", "passclr", "decal", "blend"}
    assert presets["modulate"]["color"] == {
        "a": "zero",
        "b": "texture",
        "c": "raster",
        "d": "zero",
        "bias": 0.0,
        "scale": 1.0,
    }
    assert presets["decal"]["color"]["c"] == "texture_alpha"  # lerp by the texture's alpha
    assert presets["decal"]["alpha"]["d"] == "raster"


def test_shader_endpoint_follows_the_ubershader_setting() -> None:
    with TestClient(create_app(Settings(ubershader=True)), base_url="http://localhost") as c:
        jobs = c.app.state.worker.jobs_done  # type: ignore[attr-defined]
        data = c.post("/v1/shader", json=SMALL).json()
        assert c.app.state.worker.jobs_done == jobs  # type: ignore[attr-defined]  # no GL work
    assert data["key"]["channels"][0]["material_source"] == "uber"
    assert "u_mask" in data["vertex"]


def test_health_readiness_metrics(client: TestClient) -> None:
    assert client.get("/healthz").json() == {"status": "ok"}
    ready = client.get("/readyz")
    assert ready.status_code == 200 and ready.json()["status"] == "ready"
    assert ready.json()["jit"] == "nopt"  # llvmpipe's fast-compile JIT mode, the default
    post(client, SMALL)
    text = client.get("/metrics").text
    assert 'toonlit_requests_total{route="/v1/render",status="200"}' in text
    assert 'toonlit_stage_seconds_bucket{le="+Inf",stage="raster"}' in text
    assert "toonlit_program_cache_hits" in text and "toonlit_program_cache_misses" in text
    assert "toonlit_queue_depth 0.0" in text


# ---- bad input ------------------------------------------------------------------------------


def _glb_with_uri(uri: str) -> str:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    return base64.b64encode(b.glb(buffer_uri=uri)).decode()


def _gltf_with(**changes: Any) -> dict[str, Any]:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}, **changes.pop("prim", {})}])
    doc = b.gltf()
    for k, v in changes.items():
        if k == "buffer_uri":
            doc["buffers"][0]["uri"] = v
        elif k == "image_uri":
            doc["images"] = [{"uri": v}]
        else:
            doc[k] = v
    return doc


def _short_buffer() -> dict[str, Any]:
    doc = _gltf_with()
    doc["accessors"][0]["count"] = 5
    return doc


LIGHT = {"kind": "spot", "position": [0, 0, 1], "direction": [0, 0, -1]}
M = {"builtin": "cube"}
BAD: list[tuple[str, Any, str, int, list[Any] | None]] = [
    # (id, body, content type, status, loc)
    ("malformed-json", b'{"mesh": {"builtin": ', "application/json", 400, None),
    ("not-json-at-all", b"\xff\xfe\x00", "application/json", 400, None),
    ("empty-body", b"", "application/json", 400, None),
    ("unknown-field", {"mesh": M, "lihgts": []}, "application/json", 422, ["lihgts"]),
    ("no-mesh", {"image": {}}, "application/json", 422, ["mesh"]),
    (
        "width-over-4096",
        {"mesh": M, "image": {"width": 5000}},
        "application/json",
        422,
        ["image", "width"],
    ),
    (
        "colour-over-255",
        {"mesh": M, "registers": {"material0": [256, 0, 0, 0]}},
        "application/json",
        422,
        ["registers", "material0", 0],
    ),
    (
        "nine-lights",
        {"mesh": M, "lights": [{"kind": "point", "position": [0, 0, 1]}] * 9},
        "application/json",
        422,
        ["lights"],
    ),
    ("nine-texgens", {"mesh": M, "texgens": [{}] * 9}, "application/json", 422, ["texgens"]),
    (
        "nine-stages",
        {"mesh": M, "stages": [{"preset": "passclr"}] * 9},
        "application/json",
        422,
        ["stages"],
    ),
    (
        "nine-textures",
        {"mesh": M, "textures": [{"rows": [[[0, 0, 0, 0]]]}] * 9},
        "application/json",
        422,
        ["textures"],
    ),
    (
        "light-too-far",
        {"mesh": M, "lights": [{**LIGHT, "position": [2e7, 0, 0]}]},
        "application/json",
        422,
        ["lights", 0, "position"],
    ),
    (
        "zero-direction",
        {"mesh": M, "lights": [{**LIGHT, "direction": [0, 0, 0]}]},
        "application/json",
        422,
        ["lights", 0, "direction"],
    ),
    (
        "cutoff-over-90",
        {"mesh": M, "lights": [{**LIGHT, "spot": {"cutoff": 91}}]},
        "application/json",
        422,
        ["lights", 0, "spot", "cutoff"],
    ),
    (
        "ref-distance-zero",
        {"mesh": M, "lights": [{**LIGHT, "distance": {"ref_distance": 0}}]},
        "application/json",
        422,
        ["lights", 0, "distance", "ref_distance"],
    ),
    (
        "ref-brightness-one",
        {"mesh": M, "lights": [{**LIGHT, "distance": {"ref_brightness": 1}}]},
        "application/json",
        422,
        ["lights", 0, "distance", "ref_brightness"],
    ),
    (
        "coefficient-over-1e6",
        {"mesh": M, "lights": [{**LIGHT, "a": [0, 2e6, 0]}]},
        "application/json",
        422,
        ["lights", 0, "a", 1],
    ),
    (
        "preset-over-1e6",
        {"mesh": M, "lights": [{**LIGHT, "spot": {"cutoff": 0.01, "fn": "ring1"}}]},
        "application/json",
        422,
        ["lights", 0, "spot"],
    ),
    (
        "texture-over-1024",
        {"mesh": M, "texgens": [{}], "textures": [{"rows": [[[0, 0, 0, 0]]] * 1025}]},
        "application/json",
        422,
        ["textures", 0, "rows"],
    ),
    (
        "mesh-coordinate-over-1e6",
        {"mesh": {"arrays": {"positions": [[0, 0, 0], [1, 0, 0], [0, 2e6, 0]]}}},
        "application/json",
        422,
        ["mesh", "arrays", "positions", 2],
    ),
    (
        "mask-names-absent-light",
        {"mesh": M, "channels": {"color0": {"lights": [4]}}},
        "application/json",
        422,
        ["channels", "color0", "lights", 0],
    ),
    (
        "stage-names-absent-texture",
        {"mesh": M, "texgens": [{}], "stages": [{"preset": "replace"}]},
        "application/json",
        422,
        ["stages", 0, "texture"],
    ),
    (
        "stage-names-absent-texgen",
        {"mesh": M, "textures": [{"rows": [[[0, 0, 0, 0]]]}], "stages": [{}]},
        "application/json",
        422,
        ["stages", 0, "texgen"],
    ),
    (
        "index-out-of-range",
        {
            "mesh": {
                "arrays": {"positions": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "indices": [0, 1, 7]}
            }
        },
        "application/json",
        422,
        ["mesh", "arrays", "indices", 2],
    ),
    (
        "ragged-texture",
        {"mesh": M, "texgens": [{}], "textures": [{"rows": [[[0, 0, 0, 0]], [[0, 0, 0, 0]] * 2]}]},
        "application/json",
        422,
        ["textures", 0, "rows", 1],
    ),
    (
        "eye-equals-target",
        {"mesh": M, "camera": {"eye": [1, 1, 1], "target": [1, 1, 1]}},
        "application/json",
        422,
        ["camera", "eye"],
    ),
    (
        "up-parallel",
        {"mesh": M, "camera": {"eye": [0, 3, 0], "up": [0, 1, 0]}},
        "application/json",
        422,
        ["camera", "up"],
    ),
    (
        "near-over-far",
        {"mesh": M, "camera": {"near": 5, "far": 1}},
        "application/json",
        422,
        ["camera", "near"],
    ),
    (
        "gltf-relative-uri",
        {"mesh": {"gltf": _gltf_with(buffer_uri="model.bin")}},
        "application/json",
        422,
        ["mesh", "gltf", "buffers", 0, "uri"],
    ),
    (
        "gltf-file-uri",
        {"mesh": {"gltf": _gltf_with(buffer_uri="file:///etc/passwd")}},
        "application/json",
        422,
        ["mesh", "gltf", "buffers", 0, "uri"],
    ),
    (
        "gltf-http-uri",
        {"mesh": {"gltf": _gltf_with(buffer_uri="http://example.com/x.bin")}},
        "application/json",
        422,
        ["mesh", "gltf", "buffers", 0, "uri"],
    ),
    (
        "gltf-absolute-path",
        {"mesh": {"gltf": _gltf_with(buffer_uri="/etc/passwd")}},
        "application/json",
        422,
        ["mesh", "gltf", "buffers", 0, "uri"],
    ),
    (
        "gltf-image-uri",
        {"mesh": {"gltf": _gltf_with(image_uri="../../etc/shadow.png")}},
        "application/json",
        422,
        ["mesh", "gltf", "images", 0, "uri"],
    ),
    (
        "glb-file-uri",
        {"mesh": {"glb": _glb_with_uri("file:///etc/passwd")}},
        "application/json",
        422,
        ["mesh", "glb", "buffers", 0, "uri"],
    ),
    (
        "glb-http-uri",
        {"mesh": {"glb": _glb_with_uri("https://example.com/a.bin")}},
        "application/json",
        422,
        ["mesh", "glb", "buffers", 0, "uri"],
    ),
    (
        "glb-relative-uri",
        {"mesh": {"glb": _glb_with_uri("a.bin")}},
        "application/json",
        422,
        ["mesh", "glb", "buffers", 0, "uri"],
    ),
    (
        "mesh-file-form",
        {"mesh": {"file": "/etc/passwd"}},
        "application/json",
        422,
        ["mesh", "file"],
    ),
    (
        "unknown-primitive-mode",
        {"mesh": {"gltf": _gltf_with(prim={"mode": 7})}},
        "application/json",
        422,
        ["mesh", "gltf", "meshes", 0, "primitives", 0, "mode"],
    ),
    (
        "unknown-extension",
        {"mesh": {"gltf": _gltf_with(extensionsRequired=["KHR_texture_basisu"])}},
        "application/json",
        422,
        ["mesh", "gltf", "extensionsRequired"],
    ),
    (
        "buffer-shorter-than-accessor",
        {"mesh": {"gltf": _short_buffer()}},
        "application/json",
        422,
        ["mesh", "gltf", "accessors", 0],
    ),
    ("bad-base64-glb", {"mesh": {"glb": "***"}}, "application/json", 422, ["mesh", "glb"]),
    (
        "too-many-vertices",
        {"mesh": {"builtin": "sphere", "detail": 8}},
        "application/json",
        413,
        ["mesh"],
    ),
    (
        "too-many-pixels",
        {"mesh": M, "image": {"width": 2048, "height": 2048}},
        "application/json",
        413,
        ["image"],
    ),
    (
        "oversized-body",
        b'{"mesh": {"glb": "' + b"A" * 2_100_000 + b'"}}',
        "application/json",
        413,
        None,
    ),
    ("wrong-media-type", json.dumps({"mesh": M}), "text/plain", 415, None),
    ("no-media-type", json.dumps({"mesh": M}), "", 415, None),
    (
        "nested-20000-deep",
        b'{"mesh": {"gltf": ' + b"[" * 20000 + b"]" * 20000 + b"}}",
        "application/json",
        400,
        None,
    ),
    (
        "string-number",
        {"mesh": M, "image": {"width": "64"}},
        "application/json",
        422,
        ["image", "width"],
    ),
]


@pytest.mark.parametrize(("name", "body", "ctype", "status", "loc"), BAD, ids=[b[0] for b in BAD])
def test_bad_input_is_a_problem(
    client: TestClient, name: str, body: Any, ctype: str, status: int, loc: list[Any] | None
) -> None:
    data = body if isinstance(body, bytes | str) else json.dumps(body)
    r = client.post("/v1/render", content=data, headers={"Content-Type": ctype} if ctype else {})
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == "application/problem+json"
    problem = r.json()
    assert {"type", "title", "status", "detail"} <= set(problem) and problem["status"] == status
    assert "Traceback" not in r.text
    if loc is not None:
        assert loc in [e["loc"] for e in problem["errors"]], problem


def test_bad_input_set_is_large_enough() -> None:
    assert len(BAD) >= 30


def test_service_still_renders_after_bad_input(client: TestClient) -> None:
    for _, body, ctype, _, _ in BAD[:10]:
        data = body if isinstance(body, bytes | str) else json.dumps(body)
        client.post("/v1/render", content=data, headers={"Content-Type": ctype})
    assert post(client, SMALL).status_code == 200


def test_not_acceptable(client: TestClient) -> None:
    r = post(client, SMALL, "text/html")
    assert r.status_code == 406 and r.headers["content-type"] == "application/problem+json"


def test_unknown_route_is_a_problem(client: TestClient) -> None:
    r = client.get("/v2/nothing")
    assert r.status_code == 404 and r.headers["content-type"] == "application/problem+json"


def test_multipart_mesh_part_must_be_a_glb(client: TestClient) -> None:
    files = {"scene": (None, "{}", "application/json"), "mesh": ("x.txt", b"hello", "text/plain")}
    r = client.post("/v1/render", files=files)
    assert r.status_code == 415 and r.json()["errors"][0]["loc"] == ["mesh"]


def test_a_named_file_is_never_opened(client: TestClient, tmp_path: Path) -> None:
    secret = tmp_path / "secret.bin"
    secret.write_bytes(b"\0" * 36)
    opened: list[str] = []
    watching = threading.Event()

    def hook(event: str, args: tuple[Any, ...]) -> None:
        if watching.is_set() and event == "open" and args and str(args[0]).endswith("secret.bin"):
            opened.append(str(args[0]))

    sys.addaudithook(hook)  # audit hooks cannot be removed; this one only watches this test
    watching.set()
    try:
        for uri in (
            str(secret),
            f"file://{secret}",
            secret.name,
            f"../{tmp_path.name}/{secret.name}",
        ):
            r = post(client, {"mesh": {"gltf": _gltf_with(buffer_uri=uri)}})
            assert r.status_code == 422
            r = post(client, {"mesh": {"glb": _glb_with_uri(uri)}})
            assert r.status_code == 422
        assert post(client, {"mesh": {"file": str(secret)}}).status_code == 422
        assert post(client, SMALL).status_code == 200  # the hook sees opens: the render works
    finally:
        watching.clear()
    assert opened == []


def test_sixteen_concurrent_requests_equal_their_serial_renders(client: TestClient) -> None:
    scenes = []
    for i in range(16):
        s = json.loads(json.dumps(SMALL))
        s["lights"][0]["position"] = [float(i % 4) - 1.5, 2.0, 3.0]
        s["registers"] = {"material1": [255, 255 - 8 * i, 255, 255]}
        scenes.append(s)
    serial = [post(client, s).content for s in scenes]
    results: list[bytes | None] = [None] * 16

    def one(i: int) -> None:
        r = post(client, scenes[i])
        assert r.status_code == 200
        results[i] = r.content

    threads = [threading.Thread(target=one, args=(i,)) for i in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert results == serial
    assert len(set(serial)) > 1


def test_openapi_yaml_is_what_the_app_publishes(client: TestClient) -> None:
    pinned = yaml.safe_load((ROOT / "openapi.yaml").read_text())
    assert pinned == client.get("/openapi.json").json(), "openapi.yaml is stale: run `make openapi`"
    render = pinned["paths"]["/v1/render"]["post"]
    assert set(render["responses"]["200"]["content"]) == {
        "image/png",
        "image/apng",
        "application/json",
        "application/zip",
    }
    assert render["responses"]["200"]["content"]["image/png"]["schema"]["format"] == "binary"
    assert "Scene" in pinned["components"]["schemas"]


def test_metrics_text_format() -> None:
    from service.http.metrics import Metrics

    m = Metrics()
    m.requests.labels(route="/r", status="200").inc()
    m.stage_seconds.labels(stage="raster").observe(0.003)
    m.gauge("toonlit_g", "a gauge", lambda: 4.0)
    text = m.render().decode()
    assert 'toonlit_requests_total{route="/r",status="200"} 1.0' in text
    assert 'toonlit_stage_seconds_bucket{le="0.0025",stage="raster"} 0.0' in text
    assert 'toonlit_stage_seconds_bucket{le="0.005",stage="raster"} 1.0' in text
    assert 'toonlit_stage_seconds_count{stage="raster"} 1.0' in text and "toonlit_g 4.0" in text
    assert "_created" not in text
    # a second app's registry is its own: the names do not clash
    Metrics().requests.labels(route="/r", status="200").inc()


def test_zip_scene_json_round_trips(client: TestClient) -> None:
    body = {**SMALL, "outputs": {"images": ["final"], "vertices": False}}
    first = zipfile.ZipFile(io.BytesIO(post(client, body, "application/zip").content))
    filled = json.loads(first.read("scene.json"))
    assert filled["lights"][0]["spot"] == {"cutoff": 30.0, "fn": "off"}  # defaults are spelled out
    again = post(client, filled)  # the filled-in scene is itself a valid scene: same image
    assert again.status_code == 200 and again.content == first.read("final.png")


def test_no_temporary_file_is_left_behind(client: TestClient) -> None:
    import tempfile

    from renderer.images import temp_root

    roots = [Path(temp_root() or tempfile.gettempdir()), Path(tempfile.gettempdir())]

    def ours() -> set[Path]:
        return {p for r in roots for p in r.glob("toonlit-*")}

    before = ours()
    png = base64.b64encode(b"\x89PNG\r\n\x1a\n" + b"\0" * 40).decode()  # a PNG header, then garbage
    bad = {**SMALL, "textures": [{"png": png}]}
    assert post(client, bad).status_code == 422
    assert post(client, SMALL, "application/zip").status_code == 200
    files = {
        "scene": (None, "{}", "application/json"),
        "mesh": ("m.glb", b"glTF" + b"\0" * 1_500_000, "model/gltf-binary"),
    }
    assert client.post("/v1/render", files=files).status_code == 422
    assert ours() == before


def test_settings_from_the_environment_name_every_bad_variable() -> None:
    from renderer.envflags import EnvError

    s = Settings.from_env({"TOONLIT_RENDER_TIMEOUT": "1.5", "TOONLIT_UBERSHADER": " Yes "})
    assert s.render_timeout == 1.5 and s.ubershader is True
    assert Settings.from_env({"TOONLIT_UBERSHADER": "off"}).ubershader is False
    with pytest.raises(EnvError) as e:
        Settings.from_env(
            {
                "TOONLIT_MAX_PIXELS": "-4",
                "TOONLIT_RENDER_TIMEOUT": "soon",
                "TOONLIT_UBERSHADER": "2",
            }
        )
    message = str(e.value)
    assert "TOONLIT_MAX_PIXELS='-4': Input should be greater than 0" in message
    assert "TOONLIT_RENDER_TIMEOUT='soon' is not a number" in message
    assert "TOONLIT_UBERSHADER='2' is not a yes/no value" in message


def test_a_misspelt_setting_is_reported_at_start_up(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    from service.settings import unknown_names

    assert unknown_names({"TOONLIT_QUEUESIZE": "4", "TOONLIT_SHARED": "/x", "HOME": "/"}) == [
        "TOONLIT_QUEUESIZE"
    ]
    monkeypatch.setenv("TOONLIT_QUEUESIZE", "4")
    with caplog.at_level("WARNING", logger="toonlit.app"):
        create_app(Settings())
    assert "ignoring TOONLIT_QUEUESIZE: no setting has that name" in caplog.text


def test_a_dump_too_large_for_the_service_is_refused_naming_the_field() -> None:
    from renderer.gx.evaluate import dump_values
    from schemas.boundary import to_render_scene
    from schemas.parse import parse_scene

    scene = {**SMALL, "outputs": {"vertices": True, "vertex_detail": True}}
    # sphere detail 2: 162 vertices x (14 + 2 for the texgen + 2 for its texel) without detail
    render_scene = to_render_scene(parse_scene(scene))
    plain = dump_values(render_scene, detail=False)
    full = dump_values(render_scene, detail=True)
    assert plain == 162 * 18 and full > plain
    with TestClient(create_app(Settings(max_dump_values=plain)), base_url="http://localhost") as c:
        r = post(c, scene, "application/json")
        assert r.status_code == 413, r.text
        assert r.headers["content-type"] == "application/problem+json"
        problem = r.json()
        assert problem["errors"][0]["loc"] == ["outputs", "vertex_detail"]
        assert f"the per-vertex dump would hold {full:,} numbers" in problem["detail"]
        assert "TOONLIT_MAX_DUMP_VALUES" in problem["detail"]
        assert f"set outputs.vertex_detail to false ({plain:,} numbers)" in problem["detail"]
        plain_scene = {**scene, "outputs": {"vertices": True}}
        assert post(c, plain_scene, "application/json").status_code == 200  # at the limit
        assert post(c, scene, "image/png").status_code == 200  # a PNG carries no dump
    with TestClient(
        create_app(Settings(max_dump_values=plain - 1)), base_url="http://localhost"
    ) as c:
        r = post(c, {**scene, "outputs": {"vertices": True}}, "application/zip")
        assert r.status_code == 413
        assert r.json()["errors"][0]["loc"] == ["outputs", "vertices"]
        assert "ask for image/png" in r.json()["detail"]
        no_dump = {**scene, "outputs": {"vertices": False}}
        assert post(c, no_dump, "application/zip").status_code == 200


def test_a_glb_with_a_negative_stride_is_a_422_and_the_worker_lives(client: TestClient) -> None:
    """A negative byteStride used to pass the bounds check and crash the whole process in a
    strided read outside the buffer. Now: a problem naming the field, and the next render works."""
    b = Builder()
    quad = np.array([[0, 0, 0, 0, 0, 1], [1, 0, 0, 0, 0, 1], [0, 1, 0, 0, 0, 1]], np.float32)
    view = b.view(quad.tobytes())
    b.doc["bufferViews"][view]["byteStride"] = -24
    b.doc["accessors"].append(
        {"bufferView": view, "byteOffset": 48, "componentType": 5126, "count": 3, "type": "VEC3"}
    )
    b.mesh([{"attributes": {"POSITION": 0}}])
    files = {
        "scene": (
            None,
            json.dumps({k: v for k, v in SMALL.items() if k != "mesh"}),
            "application/json",
        ),
        "mesh": ("bad.glb", b.glb(), "model/gltf-binary"),
    }
    r = client.post("/v1/render", files=files, headers={"Accept": "application/json"})
    assert r.status_code == 422, r.text
    assert r.headers["content-type"] == "application/problem+json"
    error = r.json()["errors"][0]
    assert error["loc"] == ["mesh", "mesh", "bufferViews", 0, "byteStride"]
    assert "from 4 to 252" in error["msg"] and "-24" in error["msg"]
    assert post(client, SMALL).status_code == 200


def test_a_large_render_trims_the_heap_after_its_answer(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    from service import memory

    assert memory.release_free_memory() is True  # glibc, as on every machine this runs
    calls: list[int] = []
    monkeypatch.setattr(memory, "release_free_memory", lambda: calls.append(1))
    assert post(client, SMALL).status_code == 200
    assert calls == []  # a small render skips it
    large = {**SMALL, "image": {"width": 1024, "height": 1024}}
    monkeypatch.setattr(memory, "LARGE_PIXELS", 1024 * 1024)
    r = post(client, large)
    assert r.status_code == 200 and r.content.startswith(b"\x89PNG")
    assert calls == [1]  # once, after the answer


def test_a_malformed_multipart_body_is_a_400_without_log_noise(
    client: TestClient, caplog: pytest.LogCaptureFixture
) -> None:
    body = b"--xyz\r\nContent-Disposition: form-data; name=scene\r\n\r\n{}\r\n--xy"
    with caplog.at_level("WARNING"):
        r = client.post(
            "/v1/render",
            content=b"-" + body,
            headers={"Content-Type": "multipart/form-data; boundary=xyz"},
        )
    assert r.status_code == 400 and r.headers["content-type"] == "application/problem+json"
    assert "cannot be parsed" in r.json()["detail"] and "boundary" in r.json()["detail"]
    assert [rec.getMessage() for rec in caplog.records if "multipart" in rec.name] == []


def test_the_service_guide_names_every_setting() -> None:
    guide = (ROOT / "docs" / "service.md").read_text()
    missing = [env_name(f) for f in Settings.model_fields if f"`{env_name(f)}`" not in guide]
    assert not missing, f"docs/service.md's settings table lacks {missing}"
