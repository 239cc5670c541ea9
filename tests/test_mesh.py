"""Mesh loading: every shared model, glTF features, and each refusal."""

from __future__ import annotations

import json
import random
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from renderer import builtins, gltf, load
from renderer import mesh as meshes
from renderer.errors import LimitError, MeshError
from tests.gltf_builder import TRI, Builder, pack_glb

GLB_MODELS = [
    "BoxInterleaved.glb",
    "BoxTextured.glb",
    "CesiumMilkTruck.glb",
    "Duck.glb",
    "boolean.glb",
    "cubevc.glb",
    "monkey.glb",
    "nested.glb",
    "no_indices_3storybuilding.glb",
    "pins.glb",
    "simple_pole.glb",
    "testplate.glb",
]
EXTERNAL = ["TestScene.gltf", "Mesh_PrimitiveMode_04.gltf"]
EMBEDDED_JSON = ["rgb_cube_with_primitives.gltf"]


# ---- an independent reader of POSITION data, the oracle for vertex order ----------------------


def _glb_parts(data: bytes) -> tuple[dict[str, Any], bytes]:
    (json_len,) = struct.unpack_from("<I", data, 12)
    doc = json.loads(data[20 : 20 + json_len])
    rest = 20 + json_len
    for start in (rest + (-rest % 4), rest):  # some writers skip the chunk padding
        if start + 8 <= len(data) and struct.unpack_from("<I", data, start + 4)[0] == 0x004E4942:
            (n,) = struct.unpack_from("<I", data, start)
            return doc, data[start + 8 : start + 8 + n]
    return doc, b""


def _trs(node: dict[str, Any]) -> np.ndarray:
    if "matrix" in node:
        return np.array(node["matrix"], dtype=float).reshape(4, 4, order="F")
    x, y, z, w = node.get("rotation", [0, 0, 0, 1])
    rot = np.array(
        [
            [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
        ]
    )
    out = np.eye(4)
    out[:3, :3] = rot @ np.diag(node.get("scale", [1, 1, 1]))
    out[:3, 3] = node.get("translation", [0, 0, 0])
    return out


def _positions_oracle(doc: dict[str, Any], buffers: list[bytes]) -> list[np.ndarray]:
    """World POSITION arrays per primitive, in node-traversal order (recursive walk)."""
    out: list[np.ndarray] = []

    def walk(i: int, parent: np.ndarray) -> None:
        node = doc["nodes"][i]
        world = parent @ _trs(node)
        if "mesh" in node:
            for prim in doc["meshes"][node["mesh"]]["primitives"]:
                acc = doc["accessors"][prim["attributes"]["POSITION"]]
                view = doc["bufferViews"][acc["bufferView"]]
                stride = view.get("byteStride", 12)
                base = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
                buf = buffers[view["buffer"]]
                pts = np.array(
                    [struct.unpack_from("<3f", buf, base + k * stride) for k in range(acc["count"])]
                )
                out.append(pts @ world[:3, :3].T + world[:3, 3])
        for c in node.get("children", []):
            walk(c, world)

    for r in doc["scenes"][doc.get("scene", 0)]["nodes"]:
        walk(r, np.eye(4))
    return out


def _oracle_for(path: Path) -> list[np.ndarray]:
    data = path.read_bytes()
    if path.suffix == ".glb":
        doc, blob = _glb_parts(data)
        buffers = [blob if "uri" not in b else b"" for b in doc["buffers"]]
    else:
        import base64

        doc = json.loads(data)
        buffers = []
        for b in doc["buffers"]:
            uri = b["uri"]
            buffers.append(
                base64.b64decode(uri.split(",", 1)[1])
                if uri.startswith("data:")
                else (path.parent / uri).read_bytes()
            )
    return _positions_oracle(doc, buffers)


def _check_order(mesh: meshes.Mesh, path: Path) -> None:
    prims = _oracle_for(path)
    assert mesh.vertex_count == sum(p.shape[0] for p in prims)
    np.testing.assert_allclose(mesh.positions[0], prims[0][0], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(mesh.positions[-1], prims[-1][-1], rtol=1e-6, atol=1e-6)
    offset = 0
    for p in prims:  # every primitive lies where the traversal puts it
        np.testing.assert_allclose(
            mesh.positions[offset : offset + p.shape[0]], p, rtol=1e-6, atol=1e-5
        )
        offset += p.shape[0]


@pytest.mark.parametrize("name", GLB_MODELS)
def test_every_glb_model_loads_in_gltf_order(assets: Path, name: str) -> None:
    mesh = gltf.from_glb((assets / name).read_bytes())
    assert mesh.triangle_count > 0
    assert np.isfinite(mesh.normals).all()
    assert mesh.indices.max() < mesh.vertex_count
    _check_order(mesh, assets / name)


@pytest.mark.parametrize("name", EMBEDDED_JSON)
def test_embedded_gltf_json_loads(assets: Path, name: str) -> None:
    mesh = gltf.from_gltf(json.loads((assets / name).read_text()))
    _check_order(mesh, assets / name)


@pytest.mark.parametrize("name", EXTERNAL)
def test_external_bin_loads_through_the_file_form_only(assets: Path, name: str) -> None:
    doc = json.loads((assets / name).read_text())
    with pytest.raises(MeshError) as exc:
        gltf.from_gltf(doc)
    assert exc.value.loc == ("mesh", "gltf", "buffers", 0, "uri")
    assert "external URI" in exc.value.msg
    mesh = load.load_file(str(assets / name))
    _check_order(mesh, assets / name)


def test_known_counts(assets: Path) -> None:
    assert gltf.from_glb((assets / "Duck.glb").read_bytes()).vertex_count == 2399
    assert gltf.from_glb((assets / "CesiumMilkTruck.glb").read_bytes()).vertex_count == 3564
    assert gltf.from_glb((assets / "monkey.glb").read_bytes()).vertex_count == 1966


def test_vertex_colours_become_8_bit(assets: Path) -> None:
    mesh = gltf.from_glb((assets / "cubevc.glb").read_bytes())
    assert mesh.colors0 is not None and mesh.colors0.dtype == np.uint8
    assert mesh.colors0.shape == (mesh.vertex_count, 4)


def test_missing_normals_are_computed_smooth(assets: Path) -> None:
    mesh = gltf.from_glb((assets / "pins.glb").read_bytes())  # no NORMAL
    lengths = np.linalg.norm(mesh.normals, axis=1)
    assert np.allclose(lengths[lengths > 0], 1.0)
    # vertices at the same position share one normal
    _, first, inverse = np.unique(mesh.positions, axis=0, return_index=True, return_inverse=True)
    np.testing.assert_allclose(mesh.normals, mesh.normals[first][inverse.reshape(-1)], atol=1e-12)


def test_embedded_images_are_kept(assets: Path) -> None:
    mesh = gltf.from_glb((assets / "Duck.glb").read_bytes())
    assert len(mesh.images) == 1 and mesh.images[0][:4] == b"\x89PNG"


# ---- features -----------------------------------------------------------------------------------


def test_triangle_strip_and_fan_are_converted() -> None:
    b = Builder()
    quad = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 2, 0]], dtype=np.float32)
    b.mesh([{"attributes": {"POSITION": b.accessor(quad)}, "mode": 5}])
    b.mesh([{"attributes": {"POSITION": b.accessor(quad)}, "mode": 6}])
    mesh = gltf.from_gltf(b.gltf())
    assert mesh.vertex_count == 10
    # strip (glTF 2.0: v_i, v_{i+1+i%2}, v_{i+2-i%2}): (0,1,2), (1,3,2), (2,3,4); fan: (1,2,0), ...
    assert mesh.indices.tolist() == [
        [0, 1, 2],
        [1, 3, 2],
        [2, 3, 4],
        [6, 7, 5],
        [7, 8, 5],
        [8, 9, 5],
    ]


def test_node_transforms_apply_to_positions_and_normals() -> None:
    b = Builder()
    normals = np.array([[0, 0, 1]] * 3, dtype=np.float32)
    b.mesh(
        [{"attributes": {"POSITION": b.accessor(TRI), "NORMAL": b.accessor(normals)}}],
        {
            "translation": [10, 0, 0],
            "rotation": [0, 0.7071067811865476, 0, 0.7071067811865476],
            "scale": [2, 2, 2],
        },
    )
    mesh = gltf.from_gltf(b.gltf())
    np.testing.assert_allclose(
        mesh.positions[1], [10, 0, -2], atol=1e-6
    )  # x axis rotated onto -z, doubled
    np.testing.assert_allclose(mesh.normals[0], [1, 0, 0], atol=1e-6)


def test_normalised_integer_accessors() -> None:
    b = Builder()
    col = np.array([[255, 0, 128, 255], [0, 255, 0, 64], [10, 20, 30, 40]], dtype=np.uint8)
    uv = np.array([[0, 0], [65535, 32768], [65535, 65535]], dtype=np.uint16)
    nrm = np.array([[0, 0, 127], [0, -128, 0], [127, 0, 0]], dtype=np.int8)
    b.mesh(
        [
            {
                "attributes": {
                    "POSITION": b.accessor(TRI),
                    "COLOR_0": b.accessor(col, normalized=True),
                    "TEXCOORD_0": b.accessor(uv, normalized=True),
                    "NORMAL": b.accessor(np.pad(nrm, ((0, 0), (0, 1)))[:, :3], normalized=True),
                }
            }
        ]
    )
    mesh = gltf.from_gltf(b.gltf())
    assert mesh.colors0 is not None and mesh.colors0.tolist() == col.tolist()
    assert mesh.uv0 is not None
    np.testing.assert_allclose(mesh.uv0[1], [1.0, 32768 / 65535])
    np.testing.assert_allclose(mesh.normals[1], [0, -1, 0])  # -128 clamps to -1


def test_sparse_accessor_is_applied() -> None:
    b = Builder()
    acc = b.accessor(TRI)
    idx = b.view(np.array([2], dtype=np.uint16).tobytes())
    val = b.view(np.array([[5, 5, 5]], dtype=np.float32).tobytes())
    b.doc["accessors"][acc]["sparse"] = {
        "count": 1,
        "indices": {"bufferView": idx, "componentType": 5123},
        "values": {"bufferView": val},
    }
    b.mesh([{"attributes": {"POSITION": acc}}])
    mesh = gltf.from_gltf(b.gltf())
    assert mesh.positions[2].tolist() == [5, 5, 5]


def test_sparse_accessor_without_buffer_view_starts_from_zeros() -> None:
    b = Builder()
    idx = b.view(np.array([0, 1, 2], dtype=np.uint8).tobytes())
    val = b.view(TRI.tobytes())
    b.doc["accessors"].append(
        {
            "componentType": 5126,
            "count": 3,
            "type": "VEC3",
            "sparse": {
                "count": 3,
                "indices": {"bufferView": idx, "componentType": 5121},
                "values": {"bufferView": val},
            },
        }
    )
    b.mesh([{"attributes": {"POSITION": 0}}])
    assert gltf.from_gltf(b.gltf()).positions.tolist() == TRI.tolist()


def test_interleaved_stride(assets: Path) -> None:
    mesh = gltf.from_glb((assets / "BoxInterleaved.glb").read_bytes())
    assert mesh.vertex_count == 24
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-6)


# ---- refusals -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "uri",
    ["model.bin", "file:///etc/passwd", "http://example.com/a.bin", "/etc/passwd", "../x.bin"],
)
def test_external_uri_in_gltf_json_is_refused(uri: str) -> None:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    doc = b.gltf()
    doc["buffers"][0]["uri"] = uri
    with pytest.raises(MeshError, match="external URI") as exc:
        gltf.from_gltf(doc)
    assert exc.value.loc[-1] == "uri"


def test_external_uri_in_glb_is_refused() -> None:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    with pytest.raises(MeshError, match="external URI"):
        gltf.from_glb(b.glb(buffer_uri="file:///etc/passwd"), source="glb")


def test_external_image_uri_is_refused_before_any_decoding() -> None:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    doc = b.gltf()
    doc["images"] = [{"uri": "texture.png"}]
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64,!!!not base64"
    # the URI check comes first: the bad base64 is never reached
    with pytest.raises(MeshError, match="external URI") as exc:
        gltf.from_gltf(doc)
    assert exc.value.loc == ("mesh", "gltf", "images", 0, "uri")


@pytest.mark.parametrize(("mode", "lines", "points"), [(0, 0, 3), (1, 2, 0), (2, 3, 0), (3, 2, 0)])
def test_a_model_of_points_or_lines_only_loads(mode: int, lines: int, points: int) -> None:
    b = Builder()
    idx = b.accessor(np.array([0, 1, 2, 2], np.uint16)) if mode == 1 else None
    prim: dict[str, Any] = {"attributes": {"POSITION": b.accessor(TRI)}, "mode": mode}
    if idx is not None:
        prim["indices"] = idx
    b.mesh([prim])
    m = gltf.from_gltf(b.gltf())
    assert m.triangle_count == 0 and m.vertex_count == 3
    assert (0 if m.lines is None else len(m.lines)) == lines
    assert (0 if m.points is None else len(m.points)) == points


def test_unknown_required_extension_is_refused() -> None:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    doc = b.gltf()
    doc["extensionsRequired"] = ["KHR_texture_basisu"]
    with pytest.raises(MeshError, match="KHR_texture_basisu") as exc:
        gltf.from_gltf(doc)
    assert exc.value.loc[-1] == "extensionsRequired"


def test_buffer_shorter_than_its_accessor_is_refused() -> None:
    b = Builder()
    acc = b.accessor(TRI)
    b.doc["accessors"][acc]["count"] = 4  # one more vertex than the view holds
    b.mesh([{"attributes": {"POSITION": acc}}])
    with pytest.raises(MeshError, match="buffer shorter than its accessor"):
        gltf.from_gltf(b.gltf())


def test_truncated_glb_is_refused() -> None:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    data = b.glb()
    with pytest.raises(MeshError):
        gltf.from_glb(data[:-20])
    with pytest.raises(MeshError, match="magic"):
        gltf.from_glb(b"not a glb at all, clearly")


def test_index_out_of_range_is_refused() -> None:
    b = Builder()
    b.mesh(
        [
            {
                "attributes": {"POSITION": b.accessor(TRI)},
                "indices": b.accessor(np.array([0, 1, 3], dtype=np.uint16)),
            }
        ]
    )
    with pytest.raises(MeshError, match="out of range"):
        gltf.from_gltf(b.gltf())


def test_coordinates_beyond_the_bound_after_transforms() -> None:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}], {"scale": [2e6, 2e6, 2e6]})
    with pytest.raises(MeshError, match="beyond the bound"):
        gltf.from_gltf(b.gltf())


def test_vertex_limit() -> None:
    with pytest.raises(LimitError, match="limit"):
        builtins.builtin("sphere", 5, meshes.MeshLimits(max_vertices=1000))


def test_file_form_stays_inside_the_model_folder(tmp_path: Path) -> None:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    doc = b.gltf()
    (tmp_path / "sub").mkdir()
    (tmp_path / "secret.bin").write_bytes(bytes(b.blob))
    doc["buffers"][0]["uri"] = "../secret.bin"
    (tmp_path / "sub" / "m.gltf").write_text(json.dumps(doc))
    with pytest.raises(MeshError, match="outside"):
        load.load_file(str(tmp_path / "sub" / "m.gltf"))
    doc["buffers"][0]["uri"] = "ok.bin"
    (tmp_path / "sub" / "ok.bin").write_bytes(bytes(b.blob))
    (tmp_path / "sub" / "m.gltf").write_text(json.dumps(doc))
    assert load.load_file(str(tmp_path / "sub" / "m.gltf")).vertex_count == 3


# ---- builtins -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "detail", "count"),
    [
        ("sphere", 0, 12),
        ("sphere", 5, 10242),
        ("sphere", 7, 163842),
        ("cube", 3, 24),
        ("torus", 2, 32 * 16),
        ("knot", 3, 256 * 16),
    ],
)
def test_builtins(name: str, detail: int, count: int) -> None:
    mesh = builtins.builtin(name, detail)
    assert mesh.vertex_count == count
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-9)
    # outward normals: the triangles wind counter-clockwise seen from outside
    tri = mesh.positions[mesh.indices]
    face = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert (np.einsum("ij,ij->i", face, mesh.normals[mesh.indices[:, 0]]) > 0).mean() > 0.99


def test_glb_with_padding_bytes() -> None:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    doc = json.loads(json.dumps(b.doc))
    doc["buffers"] = [{"byteLength": len(b.blob)}]
    assert gltf.from_glb(pack_glb(doc, bytes(b.blob))).vertex_count == 3


@pytest.mark.parametrize("name", ["sphere", "torus", "knot", "cube"])
@pytest.mark.parametrize("detail", [0, 2, 4])
def test_builtin_vertex_count_is_known_before_building(name: str, detail: int) -> None:
    assert (
        builtins.builtin_vertex_count(name, detail) == builtins.builtin(name, detail).vertex_count
    )


def test_builtins_are_shared_read_only() -> None:
    a = builtins.builtin("torus", 2)
    assert a is builtins.builtin("torus", 2)
    with pytest.raises(ValueError):
        a.positions[0, 0] = 5.0


@pytest.mark.parametrize(
    ("name", "detail"), [("sphere", 3), ("knot", 2), ("torus", 1), ("cube", 0)]
)
def test_a_cached_builtin_equals_a_fresh_one(name: str, detail: int) -> None:
    kept = builtins.builtin(name, detail)
    fresh = builtins._make_builtin(name, detail)
    for field in ("positions", "normals", "indices", "uv0"):
        a, b = getattr(kept, field), getattr(fresh, field)
        assert (a is None and b is None) or np.array_equal(a, b), field
    lo, hi = kept.bounds()
    assert np.array_equal(lo, fresh.positions.min(axis=0))
    assert np.array_equal(hi, fresh.positions.max(axis=0))


def test_the_builtin_cache_keeps_its_byte_budget(monkeypatch: pytest.MonkeyPatch) -> None:
    one = builtins._mesh_bytes(builtins._make_builtin("sphere", 4))
    monkeypatch.setattr(builtins, "BUILTIN_CACHE_BYTES", 2 * one)
    monkeypatch.setattr(builtins, "_kept", type(builtins._kept)())
    a = builtins.builtin("sphere", 4)
    b = builtins.builtin("torus", 3)  # about the sphere's size
    assert builtins.builtin("sphere", 4) is a  # kept: the most recently used now
    builtins.builtin("knot", 2)
    kept = set(builtins._kept)
    assert sum(builtins._mesh_bytes(m) for m in builtins._kept.values()) <= 2 * one
    assert ("sphere", 4) in kept and ("torus", 3) not in kept  # the least recent went first
    assert builtins.builtin("torus", 3) is not b  # built again
    # larger than the whole budget: built for the request, never kept
    monkeypatch.setattr(builtins, "BUILTIN_CACHE_BYTES", 1000)
    assert ("sphere", 5) not in builtins._kept and builtins.builtin("sphere", 5).vertex_count


def test_a_huge_builtin_is_refused_without_building_it() -> None:
    with pytest.raises(LimitError, match="4194304 vertices"):
        builtins.builtin("knot", 8, meshes.MeshLimits(max_vertices=2_000_000))


# ------------------------------------------------------------------ malformed models, field by field


def _textured_doc() -> dict[str, Any]:
    """A valid indexed, normalled, coloured, textured quad, interleaved (strided) positions
    and normals, and two nodes: every field the table below breaks is present."""
    b = Builder()
    quad = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float32)
    normals = np.tile(np.array([0, 0, 1], dtype=np.float32), (4, 1))
    interleaved = np.concatenate([quad, normals], axis=1)
    view = b.view(interleaved.tobytes())
    b.doc["bufferViews"][view]["byteStride"] = 24
    b.doc["accessors"] += [
        {"bufferView": view, "componentType": 5126, "count": 4, "type": "VEC3"},
        {"bufferView": view, "byteOffset": 12, "componentType": 5126, "count": 4, "type": "VEC3"},
    ]
    attrs = {
        "POSITION": 0,
        "NORMAL": 1,
        "COLOR_0": b.accessor(np.full((4, 4), 255, dtype=np.uint8), normalized=True),
        "TEXCOORD_0": b.accessor(quad[:, :2].copy()),
    }
    indices = b.accessor(np.array([0, 1, 2, 0, 2, 3], dtype=np.uint16))
    b.mesh([{"attributes": attrs, "indices": indices}], {"translation": [0, 0, 1]})
    b.doc["nodes"].append({"children": [0]})
    b.doc["scenes"][0]["nodes"] = [1]
    return b.gltf()


def _set(path: tuple[str | int, ...], value: Any) -> Any:
    def mutate(doc: dict[str, Any]) -> None:
        target: Any = doc
        for k in path[:-1]:
            target = target[k]
        target[path[-1]] = value

    return mutate


def _delete(path: tuple[str | int, ...]) -> Any:
    def mutate(doc: dict[str, Any]) -> None:
        target: Any = doc
        for k in path[:-1]:
            target = target[k]
        del target[path[-1]]

    return mutate


PRIM = ("meshes", 0, "primitives", 0)
MALFORMED = {
    # a negative stride passed the bounds check and read outside the buffer: a segfault
    "negative stride": (_set(("bufferViews", 0, "byteStride"), -24), "byteStride", "from 4 to 252"),
    "stride below the element": (
        _set(("bufferViews", 0, "byteStride"), 8),
        0,
        "less than",
    ),
    "stride over 252": (_set(("bufferViews", 0, "byteStride"), 256), "byteStride", "from 4 to 252"),
    "fractional stride": (_set(("bufferViews", 0, "byteStride"), 24.5), "byteStride", "whole"),
    "no byteLength": (_delete(("bufferViews", 0, "byteLength")), "byteLength", "whole number"),
    "negative view offset": (
        _set(("bufferViews", 0, "byteOffset"), -8),
        "byteOffset",
        "at least 0",
    ),
    "negative accessor offset": (
        _set(("accessors", 1, "byteOffset"), -4),
        "byteOffset",
        "at least 0",
    ),
    "count as text": (_set(("accessors", 0, "count"), "4"), "count", "'4'"),
    "negative count": (_set(("accessors", 0, "count"), -1), "count", "from 0 to 12000000"),
    # without a bufferView an accessor is zeros: its count is bounded before any allocation
    "huge count": (_delete(("accessors", 0, "bufferView")), "count", "from 0 to 12000000"),
    "unhashable componentType": (
        _set(("accessors", 0, "componentType"), {}),
        "componentType",
        "componentType",
    ),
    "POSITION as VEC2": (
        _set(("accessors", 0, "type"), "VEC2"),
        "type",
        "POSITION must be VEC3",
    ),
    "float indices": (
        _set(("accessors", 4, "componentType"), 5126),
        "componentType",
        "indices needs",
    ),
    "NORMAL count differs": (_set(("accessors", 1, "count"), 3), "NORMAL", "POSITION has 4"),
    "mode as text": (_set((*PRIM, "mode"), "triangles"), "mode", "whole number"),
    "primitives not a list": (
        _set(("meshes", 0, "primitives"), {}),
        "primitives",
        "must be a list",
    ),
    "primitive not an object": (_set(("meshes", 0, "primitives"), [7]), 0, "JSON object"),
    "attributes not an object": (_set((*PRIM, "attributes"), [0]), "attributes", "JSON object"),
    "node cycle": (_set(("nodes", 0, "children"), [1]), 1, "reached twice"),
    "two parents": (_set(("scenes", 0, "nodes"), [1, 0]), 0, "reached twice"),
    "children not a list": (_set(("nodes", 1, "children"), 0), "children", "must be a list"),
    "short matrix": (_set(("nodes", 0, "matrix"), [1, 0, 0, 1]), "matrix", "16 finite numbers"),
    "NaN translation": (
        _set(("nodes", 0, "translation"), [0, float("nan"), 0]),
        "translation",
        "finite",
    ),
    "boolean mesh index": (_set(("nodes", 0, "mesh"), True), "meshes", "does not exist"),
    "extension name not text": (
        _set(("extensionsRequired",), [["x"]]),
        "extensionsRequired",
        "names",
    ),
    "buffer not an object": (_set(("buffers",), ["data:,"]), 0, "JSON object"),
    "image not an object": (_set(("images",), [3]), 0, "JSON object"),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_a_malformed_field_is_named(case: str) -> None:
    """Each break gives a MeshError whose location ends at the broken field, never a numpy or
    Python error (the service would answer 500) or a crash."""
    mutate, last, fragment = MALFORMED[case]
    doc = _textured_doc()
    gltf.from_gltf(doc, limits=meshes.MeshLimits())  # the unbroken model loads
    mutate(doc)
    if case == "huge count":
        doc["accessors"][0]["count"] = 10**12
    with pytest.raises(MeshError) as exc:
        gltf.from_gltf(doc, limits=meshes.MeshLimits())
    assert exc.value.loc[0] == "mesh"
    assert exc.value.loc[-1] == last, exc.value.loc
    assert fragment in exc.value.msg, exc.value.msg


def test_sparse_count_over_the_accessor_is_refused() -> None:
    b = Builder()
    acc = b.accessor(TRI)
    b.doc["accessors"][acc]["sparse"] = {
        "count": 5,
        "indices": {
            "bufferView": b.view(np.arange(5, dtype=np.uint8).tobytes()),
            "componentType": 5121,
        },
        "values": {"bufferView": b.view(np.zeros((5, 3), np.float32).tobytes())},
    }
    b.mesh([{"attributes": {"POSITION": acc}}])
    with pytest.raises(MeshError, match="from 1 to 3") as exc:
        gltf.from_gltf(b.gltf())
    assert exc.value.loc[-2:] == ("sparse", "count")


def test_a_transform_that_overflows_is_refused_as_beyond_the_bound() -> None:
    """A scale of 1e300 makes infinite vertices: refused before smooth normals square them
    (under warnings as errors, numpy's overflow warning would fail this test)."""
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}], {"scale": [1e300, 1e300, 1e300]})
    with pytest.raises(MeshError, match="beyond the bound"):
        gltf.from_gltf(b.gltf())


_ODD_VALUES: list[Any] = [None, "x", -1, 0, 1, 2**40, 1.5, float("nan"), [], {}, [1, 2], True]


def _json_paths(value: Any, prefix: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    if prefix:
        yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _json_paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value[:4]):
            yield from _json_paths(v, (*prefix, i))


@pytest.mark.parametrize(
    "name", ["BoxInterleaved.glb", "BoxTextured.glb", "nested.glb", "pins.glb"]
)
def test_random_breaks_give_a_mesh_or_a_mesh_error(assets: Path, name: str) -> None:
    """A seeded fuzz (it found the negative-stride segfault): 150 models with one to three fields
    replaced by odd values or removed, and their binary chunk sometimes scribbled on. Each loads
    or raises MeshError; any other exception here would be a 500 from the service."""
    doc0, binary0 = gltf.parse_glb((assets / name).read_bytes())
    assert binary0 is not None
    rng = random.Random(name)
    outcomes = {"loaded": 0, "refused": 0}
    for _ in range(150):
        doc = json.loads(json.dumps(doc0))
        paths = list(_json_paths(doc))
        for _ in range(rng.randint(1, 3)):
            path = rng.choice(paths)
            target: Any = doc
            try:
                for k in path[:-1]:
                    target = target[k]
                if rng.random() < 0.2:
                    del target[path[-1]]
                else:
                    target[path[-1]] = rng.choice(_ODD_VALUES)
            except (KeyError, IndexError, TypeError):
                pass  # an earlier break removed or replaced this path's parent
        binary = bytearray(binary0)
        if rng.random() < 0.2:
            for _ in range(5):
                binary[rng.randrange(len(binary))] = rng.randrange(256)
        try:
            gltf.from_gltf(doc, bytes(binary), limits=meshes.MeshLimits(), source="glb")
            outcomes["loaded"] += 1
        except MeshError as e:
            assert e.loc[0] == "mesh" and e.msg, e
            outcomes["refused"] += 1
    assert outcomes["refused"] > 30 and outcomes["loaded"] > 10, outcomes  # both paths ran


def test_float32_copies_of_read_only_arrays_are_kept_while_the_array_lives() -> None:
    import gc

    from renderer.mesh import _FLOAT32, as_float32

    a = np.linspace(-1.0, 1.0, 9000).reshape(-1, 3)
    a[0, 0] = -1e39  # beyond float32: inf, as the GPU would take it
    a.flags.writeable = False
    b = as_float32(a)
    assert b.dtype == np.float32 and b.flags.c_contiguous and as_float32(a) is b
    assert np.isinf(b[0, 0]) and np.array_equal(b[1:], a[1:].astype(np.float32))
    writable = np.ones((3000, 3))
    assert as_float32(writable) is not as_float32(writable)  # it may change: never kept
    key = id(a)
    del a, b
    gc.collect()
    assert key not in _FLOAT32
    mesh = builtins.builtin("sphere", 5)
    assert as_float32(mesh.positions) is as_float32(mesh.positions)
