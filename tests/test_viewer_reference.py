"""A viewer reference: glTF files drawn unlit by toonlit and by three.js r187 (its GLTFLoader, in
headless Chromium's WebGL) through the camera toonlit reports, compared by silhouette and by
colour (issue 26's thresholds: IoU >= 0.97, mean sRGB difference <= 8 where both draw).

three.js comes from `make test`'s set-up (scripts/fetch_three.py, into tests/.three); the page
and its modules are served to the browser from disk through Playwright routes, so nothing here
reaches the network."""

from __future__ import annotations

import base64
import io
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from renderer.images import encode_png
from schemas.parse import parse_scene
from service.render import render_document
from tests.conftest import ASSETS, ROOT
from tests.gltf_builder import Builder, pack_glb
from tests.test_gltf_compression import _meshopt_doc, _twin_source, quantised_draco_doc
from tests.three_page import missing, page_html, three_page

SIZE = 128
IOU_MIN, MEAN_MAX = 0.97, 8.0
ORIGIN = "http://viewer.test"

PAGE = page_html(
    """
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { DRACOLoader } from 'three/addons/loaders/DRACOLoader.js';
import { MeshoptDecoder } from 'three/addons/libs/meshopt_decoder.module.js';
const draco = new DRACOLoader().setDecoderPath('/three/jsm/libs/draco/gltf/');
window.draw = async (url, view, proj, w, h) => {
  const buf = await (await fetch(url)).arrayBuffer();
  const loader = new GLTFLoader().setDRACOLoader(draco).setMeshoptDecoder(MeshoptDecoder);
  // a .gltf's external buffers resolve beside it, under /model/
  const gltf = await loader.parseAsync(buf, url.substring(0, url.lastIndexOf('/') + 1));
  const scene = gltf.scene;
  // unlit: base colour x base-colour texture (x vertex colours), as glTF's unlit extension
  scene.traverse((o) => {
    if (!o.isMesh) return;
    const unlit = (m) => new THREE.MeshBasicMaterial({ color: m.color, map: m.map,
      vertexColors: m.vertexColors, side: m.side, transparent: m.transparent,
      alphaTest: m.alphaTest, opacity: m.opacity, depthWrite: m.depthWrite });
    o.material = Array.isArray(o.material) ? o.material.map(unlit) : unlit(o.material);
  });
  return snapshot(scene, toonlitCamera(view, proj), w, h).png;
};
"""
)


@pytest.fixture(scope="module")
def viewer() -> Iterator[Any]:
    need = missing()
    if need is not None:
        pytest.fail(f"the viewer reference needs {need}")
    models: dict[str, bytes] = {}
    with three_page(ORIGIN, PAGE, models) as (page, _):
        yield page, models


def unlit_scene(glb: bytes, mesh: dict[str, Any] | None = None) -> dict[str, Any]:
    """toonlit's unlit drawing: pair 0 is the material colour (base colour x COLOR_0), times the
    base-colour texture; the automatic three-quarter camera. `mesh` (a file path, for a .gltf
    beside its .bin) replaces the embedded GLB."""
    return {
        "mesh": mesh or {"glb": base64.b64encode(glb).decode()},
        "camera": {"view": "three_quarter"},
        "image": {"width": SIZE, "height": SIZE, "background": [0, 0, 0, 0], "cull": "material"},
        "channels": {
            "color0": {"lighting": False, "material_source": "gltf"},
            "alpha0": {"lighting": False, "material_source": "gltf"},
        },
        "texgens": [{"source": "uv0"}],
        # viewers sample material textures by GL's convention (the seed rule is the console's,
        # for ramps)
        "textures": [
            {"material": "baseColor", "filter": "linear", "wrap": "repeat", "texel_rule": "gl"}
        ],
        "stages": [{"texgen": 0, "texture": 0, "raster": "pair0", "preset": "modulate"}],
        "outputs": {"images": ["final"], "vertices": False},
    }


def three_draws(viewer: Any, name: str, glb: bytes, cam: Any) -> np.ndarray:
    """The file as three.js draws it through toonlit's camera `cam`, as RGBA pixels."""
    page, models = viewer
    models[f"/model/{name}"] = glb
    url = page.evaluate(
        "([u, v, p, s]) => window.draw(u, v, p, s, s)",
        [
            f"/model/{name}",
            cam.view.reshape(-1).tolist(),
            cam.projection.reshape(-1).tolist(),
            SIZE,
        ],
    )
    png = base64.b64decode(url.split(",", 1)[1])
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"))


def compare(
    viewer: Any, name: str, glb: bytes, gl: Any, path: Path | None = None
) -> tuple[float, float]:
    """(silhouette IoU, mean sRGB difference where both draw), with both images kept as test
    artefacts. `path`: the file on disk (a .gltf with external buffers, which toonlit's
    command line reads and three.js fetches beside it)."""
    mesh = {"file": str(path)} if path is not None else None
    doc = parse_scene(unlit_scene(glb, mesh), allow_file=path is not None)
    result = render_document(doc, renderer=gl)
    ours = np.asarray(Image.open(io.BytesIO(result.images["final"])).convert("RGBA"))
    theirs = three_draws(viewer, name, glb, result.scene.camera)
    art = ROOT / "tests" / "artifacts" / "viewer"
    art.mkdir(parents=True, exist_ok=True)
    (art / f"{name}.toonlit.png").write_bytes(result.images["final"])
    (art / f"{name}.three.png").write_bytes(encode_png(np.ascontiguousarray(theirs)))
    a, b = ours[..., 3] > 0, theirs[..., 3] > 0
    # two blank images would agree: each must draw a fair part of the frame
    assert a.mean() > 0.01 and b.mean() > 0.01, (name, a.mean(), b.mean())
    union = (a | b).sum()
    iou = float((a & b).sum() / union) if union else 1.0
    both = a & b
    mean = (
        float(np.abs(ours[both][:, :3].astype(int) - theirs[both][:, :3].astype(int)).mean())
        if both.any()
        else 0.0
    )
    return iou, mean


# every model in ../shared/assets; TestScene and Mesh_PrimitiveMode_04 name external .bin
# files, which the service never opens but the command line reads (as here)
SHARED = [
    "BoxInterleaved.glb", "BoxTextured.glb", "CesiumMilkTruck.glb", "Duck.glb", "boolean.glb",
    "monkey.glb", "nested.glb", "no_indices_3storybuilding.glb", "pins.glb", "simple_pole.glb",
    "testplate.glb", "cubevc.glb", "rgb_cube_with_primitives.gltf", "TestScene.gltf",
    "Mesh_PrimitiveMode_04.gltf",
]  # fmt: skip
# what toonlit still draws otherwise than viewers, and why (issue 26, items 5 and 6): strict,
# so that each is noticed the day it agrees
KNOWN: dict[str, str] = {}


def _shared_params() -> list[Any]:
    return [
        pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=KNOWN[n])) if n in KNOWN else n
        for n in SHARED
    ]


@pytest.mark.parametrize("name", _shared_params())
def test_a_shared_model_looks_as_three_js_draws_it(viewer: Any, gl: Any, name: str) -> None:
    data = (ASSETS / name).read_bytes()
    path = None
    if name.endswith(".gltf"):
        path = ASSETS / name
        for buf in json.loads(data).get("buffers", []):
            uri = buf.get("uri", "")
            if uri and not uri.startswith("data:"):  # served beside the file to three.js
                viewer[1][f"/model/{uri}"] = (ASSETS / uri).read_bytes()
    iou, mean = compare(viewer, name, data, gl, path)
    assert iou >= IOU_MIN and mean <= MEAN_MAX, (iou, mean)


def test_the_shipped_walker_looks_as_three_js_draws_it_at_rest(viewer: Any, gl: Any) -> None:
    """examples/models/walker.glb, skinned and animated, drawn at rest by both."""
    glb = (ROOT / "examples" / "models" / "walker.glb").read_bytes()
    iou, mean = compare(viewer, "walker", glb, gl)
    assert iou >= IOU_MIN and mean <= MEAN_MAX, (iou, mean)


# ------------------------------------------------------------ byte-built files for the fixes


def _textured_quad(
    sampler: dict[str, Any], transform: dict[str, Any] | None = None, uv_scale: float = 1.0
) -> bytes:
    """A quad facing +z with a 4x4 texture of distinct colours."""
    b = Builder()
    rng = np.random.default_rng(3)
    texels = rng.integers(0, 256, (4, 4, 4), dtype=np.uint8)
    texels[..., 3] = 255
    png = encode_png(texels)
    b.doc["images"] = [{"bufferView": b.view(png), "mimeType": "image/png"}]
    b.doc["samplers"] = [sampler]
    info: dict[str, Any] = {"index": 0}
    if transform is not None:
        info["extensions"] = {"KHR_texture_transform": transform}
        b.doc["extensionsUsed"] = ["KHR_texture_transform"]
    b.doc["textures"] = [{"source": 0, "sampler": 0}]
    b.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": info}}]
    quad = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float32)
    uv = (np.array([[0, 1], [1, 1], [1, 0], [0, 0]], dtype=np.float32) * uv_scale).astype(
        np.float32
    )
    b.mesh([{"attributes": {"POSITION": b.accessor(quad), "TEXCOORD_0": b.accessor(uv)},
             "indices": b.accessor(np.array([0, 1, 2, 0, 2, 3], dtype=np.uint16)), "material": 0}])  # fmt: skip
    return b.glb()


def _built() -> dict[str, bytes]:
    nearest = {"magFilter": 9728, "minFilter": 9728}
    out = {
        "texture_transform_rotated": _textured_quad(
            {**nearest, "wrapS": 10497, "wrapT": 10497},
            {"rotation": math.pi / 6, "offset": [0.1, 0.2], "scale": [1.5, 1.0]},
        ),
        "wrap_t_unlike_s": _textured_quad(
            {**nearest, "wrapS": 10497, "wrapT": 33071}, uv_scale=2.0
        ),
    }
    # an OPAQUE material whose COLOR_0 alpha is 0.5: drawn opaque
    b = Builder()
    quad = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float32)
    col = np.array([[0.8, 0.3, 0.1, 0.5]] * 4, dtype=np.float32)
    b.doc["materials"] = [
        {"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1]}, "alphaMode": "OPAQUE"}
    ]
    b.mesh([{"attributes": {"POSITION": b.accessor(quad), "COLOR_0": b.accessor(col)},
             "indices": b.accessor(np.array([0, 1, 2, 0, 2, 3], dtype=np.uint16)), "material": 0}])  # fmt: skip
    out["opaque_with_vertex_alpha"] = b.glb()
    # strongly varying vertex colours: viewers interpolate them in linear light (item 5)
    b = Builder()
    corners = np.array([[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 1], [1, 1, 1, 1]], dtype=np.float32)
    b.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1]}}]
    b.mesh([{"attributes": {"POSITION": b.accessor(quad), "COLOR_0": b.accessor(corners)},
             "indices": b.accessor(np.array([0, 1, 2, 0, 2, 3], dtype=np.uint16)), "material": 0}])  # fmt: skip
    out["vertex_colours_gradient"] = b.glb()
    # a checkerboard repeated 30 times, seen from afar: a viewer's mipmaps average it (item 6)
    b = Builder()
    board = np.zeros((8, 8, 4), dtype=np.uint8)
    board[..., 3] = 255
    board[(np.add.outer(np.arange(8), np.arange(8)) % 2) == 0, :3] = 255
    b.doc["images"] = [{"bufferView": b.view(encode_png(board)), "mimeType": "image/png"}]
    b.doc["samplers"] = [{"magFilter": 9728, "wrapS": 10497, "wrapT": 10497}]
    b.doc["textures"] = [{"source": 0, "sampler": 0}]
    b.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    uv = np.array([[0, 30], [30, 30], [30, 0], [0, 0]], dtype=np.float32)
    b.mesh([{"attributes": {"POSITION": b.accessor(quad), "TEXCOORD_0": b.accessor(uv)},
             "indices": b.accessor(np.array([0, 1, 2, 0, 2, 3], dtype=np.uint16)), "material": 0}])  # fmt: skip
    out["checkerboard_far"] = b.glb()
    out.update(_compressed())
    out.update(_instanced_points_and_skin())
    return out


def _as_glb(doc: dict[str, Any]) -> bytes:
    """A .gltf whose buffer 0 is a data URI, as a .glb with that buffer as its BIN chunk
    (other buffers, such as meshopt's placeholders, stay as they are)."""
    doc = json.loads(json.dumps(doc))
    blob = base64.b64decode(doc["buffers"][0].pop("uri").split(",", 1)[1])
    return pack_glb(doc, blob)


def _compressed() -> dict[str, bytes]:
    """Items 1 and 2: a Draco sphere with KHR_mesh_quantization's normalized SHORT positions,
    stored as 16-bit integers as Draco encoders store them (toonlit once drew it 32,767 times
    too large), and a meshopt sphere whose decoded views
    point into a placeholder buffer with only byteLength (toonlit once refused it)."""
    pos, nor, idx = _twin_source()
    doc = quantised_draco_doc()
    prim = doc["meshes"][0]["primitives"][0]
    prim["material"] = 0
    doc["materials"] = [{"pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.5, 0.2, 1.0]}}]
    doc["nodes"][0]["scale"] = [1.5, 0.75, 1.0]
    doc["extensionsUsed"].append("KHR_mesh_quantization")
    draco = _as_glb(doc)
    doc = _meshopt_doc(pos, nor, idx)
    doc["buffers"][1].pop("extensions")  # a placeholder without the fallback flag
    doc["meshes"][0]["primitives"][0]["material"] = 0
    doc["materials"] = [{"pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.6, 0.9, 1.0]}}]
    return {"draco_quantised": draco, "meshopt_placeholder": _as_glb(doc)}


def _instanced_points_and_skin() -> dict[str, bytes]:
    """EXT_mesh_gpu_instancing with turned and scaled instances; item 8, a dense cloud of
    points sampling a gradient texture; item 9, a skin whose weights sum to 0.5 on a turned
    joint (viewers renormalise: drawn unrenormalised, the quad would be half its size)."""
    out = {}
    rng = np.random.default_rng(26)
    b = Builder()
    box = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float32)
    faces = [[0, 1, 3, 0, 3, 2], [4, 6, 7, 4, 7, 5], [0, 4, 5, 0, 5, 1],
             [2, 3, 7, 2, 7, 6], [0, 2, 6, 0, 6, 4], [1, 5, 7, 1, 7, 3]]  # fmt: skip
    col = rng.uniform(0.1, 1.0, (8, 4)).astype(np.float32)
    col[:, 3] = 1.0
    t = np.array([[x * 3.0, 0.0, z * 3.0] for x in range(4) for z in range(3)], np.float32)
    q = rng.normal(size=(12, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    s = rng.uniform(0.4, 1.2, (12, 3)).astype(np.float32)
    inst = {"TRANSLATION": b.accessor(t), "ROTATION": b.accessor(q.astype(np.float32)),
            "SCALE": b.accessor(s)}  # fmt: skip
    b.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1]}}]
    b.mesh(
        [{"attributes": {"POSITION": b.accessor(box), "COLOR_0": b.accessor(col)},
          "indices": b.accessor(np.array(faces, np.uint16).ravel()), "material": 0}],
        node={"extensions": {"EXT_mesh_gpu_instancing": {"attributes": inst}}},
    )  # fmt: skip
    b.doc["extensionsUsed"] = ["EXT_mesh_gpu_instancing"]
    out["instanced_boxes"] = b.glb()
    # 200 x 200 points over a square: denser than the pixels it covers, so both fill it
    b = Builder()
    grad = np.zeros((8, 8, 4), np.uint8)
    grad[..., 0] = np.linspace(30, 240, 8, dtype=np.uint8)[None, :]
    grad[..., 1] = np.linspace(200, 40, 8, dtype=np.uint8)[:, None]
    grad[..., 2], grad[..., 3] = 90, 255
    b.doc["images"] = [{"bufferView": b.view(encode_png(grad)), "mimeType": "image/png"}]
    b.doc["samplers"] = [{"magFilter": 9729, "minFilter": 9729}]
    b.doc["textures"] = [{"source": 0, "sampler": 0}]
    b.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    u = (np.arange(200) + 0.5) / 200
    uu, vv = np.meshgrid(u, u)
    uv = np.stack([uu.ravel(), vv.ravel()], 1).astype(np.float32)
    pts = np.stack([uv[:, 0] * 2 - 1, 1 - uv[:, 1] * 2, np.zeros(len(uv))], 1).astype(np.float32)
    b.mesh([{"attributes": {"POSITION": b.accessor(pts), "TEXCOORD_0": b.accessor(uv)},
             "mode": 0, "material": 0}])  # fmt: skip
    out["textured_points"] = b.glb()
    # a quad bound wholly to one joint with weight 0.5: the joint turns it 40 degrees and lifts it
    b = Builder()
    quad = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float32)
    b.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorFactor": [0.3, 0.8, 0.4, 1]}}]
    b.mesh([{"attributes": {"POSITION": b.accessor(quad),
                            "JOINTS_0": b.accessor(np.zeros((4, 4), np.uint8)),
                            "WEIGHTS_0": b.accessor(np.array([[0.5, 0, 0, 0]] * 4, np.float32))},
             "indices": b.accessor(np.array([0, 1, 2, 0, 2, 3], np.uint16)), "material": 0}],
           node={"skin": 0})  # fmt: skip
    h = math.radians(40) / 2
    b.doc["nodes"].append(
        {"translation": [0.5, 2.0, 0.0], "rotation": [0, 0, math.sin(h), math.cos(h)]}
    )
    b.doc["scenes"][0]["nodes"].append(len(b.doc["nodes"]) - 1)
    b.doc["skins"] = [{"joints": [len(b.doc["nodes"]) - 1]}]
    out["skin_weights_half"] = b.glb()
    return out


BUILT = _built()


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=KNOWN[n])) if n in KNOWN else n
        for n in BUILT
    ],
)
def test_a_byte_built_case_looks_as_three_js_draws_it(viewer: Any, gl: Any, name: str) -> None:
    iou, mean = compare(viewer, name, BUILT[name], gl)
    assert iou >= IOU_MIN and mean <= MEAN_MAX, (iou, mean)


def test_the_comparison_tells_a_wrong_rotation_from_the_right_one(viewer: Any, gl: Any) -> None:
    """The comparison can fail: the rotated texture drawn with the old (erratum) sign differs
    from three.js by far more than the threshold."""
    glb = BUILT["texture_transform_rotated"]
    flipped = _textured_quad(
        {"magFilter": 9728, "minFilter": 9728, "wrapS": 10497, "wrapT": 10497},
        {"rotation": -math.pi / 6, "offset": [0.1, 0.2], "scale": [1.5, 1.0]},
    )
    _, right = compare(viewer, "rotation_right", glb, gl)
    # toonlit's drawing of the opposite rotation against three.js's drawing of the file
    result = render_document(parse_scene(unlit_scene(flipped)), renderer=gl)
    ours = np.asarray(Image.open(io.BytesIO(result.images["final"])).convert("RGBA"))
    theirs = three_draws(viewer, "rotation_file", glb, result.scene.camera)
    both = (ours[..., 3] > 0) & (theirs[..., 3] > 0)
    wrong = float(np.abs(ours[both][:, :3].astype(int) - theirs[both][:, :3].astype(int)).mean())
    assert right <= MEAN_MAX < wrong, (right, wrong)
