"""Compressed glTF: KHR_draco_mesh_compression (with KHR_mesh_quantization) and
EXT_meshopt_compression (placeholder buffers, every filter), each against an uncompressed twin
or the extension's own formulas, and the limits checked before anything is decoded."""

from __future__ import annotations

import math
import tracemalloc
from typing import Any

import numpy as np
import pytest

from renderer import gltf
from renderer import mesh as meshes
from renderer.errors import LimitError, MeshError
from schemas.parse import parse_scene
from tests.conftest import ROOT
from tests.gltf_builder import TRI, Builder, spec_rotation


def _twin_source() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from renderer import builtins

    sphere = builtins.builtin("sphere", 2)
    return (
        sphere.positions.astype(np.float32),
        sphere.normals.astype(np.float32),
        sphere.indices.reshape(-1).astype(np.uint32),
    )


def _plain_twin(pos: np.ndarray, nor: np.ndarray, idx: np.ndarray) -> dict[str, Any]:
    b = Builder()
    b.mesh(
        [
            {
                "attributes": {"POSITION": b.accessor(pos), "NORMAL": b.accessor(nor)},
                "indices": b.accessor(idx),
            }
        ]
    )
    return b.gltf()


def _draco_doc(stream: bytes, n: int, n_idx: int, required: bool = True) -> dict[str, Any]:
    b = Builder()
    view = b.view(stream)
    b.doc["accessors"] = [
        {"componentType": 5126, "count": n, "type": "VEC3"},
        {"componentType": 5126, "count": n, "type": "VEC3"},
        {"componentType": 5125, "count": n_idx, "type": "SCALAR"},
    ]
    prim = {
        "attributes": {"POSITION": 0, "NORMAL": 1},
        "indices": 2,
        "extensions": {
            "KHR_draco_mesh_compression": {
                "bufferView": view,
                "attributes": {"POSITION": 0, "NORMAL": 1},
            }
        },
    }
    b.mesh([prim])
    b.doc["extensionsUsed"] = ["KHR_draco_mesh_compression"]
    if required:
        b.doc["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    return b.gltf()


def _draco_stream(pos: np.ndarray, nor: np.ndarray, idx: np.ndarray) -> bytes:
    import DracoPy

    # unique ids follow the order DracoPy adds attributes: positions first, then normals
    return bytes(
        DracoPy.encode(
            pos,
            idx.reshape(-1, 3),
            normals=nor.astype(np.float64),
            quantization_bits=0,  # lossless, so the twin's dump is identical
            preserve_order=True,
        )
    )


def _draco_ids(stream: bytes) -> dict[str, int]:
    import DracoPy

    decoded = DracoPy.decode(stream)
    kinds = {0: "POSITION", 1: "NORMAL"}
    return {
        kinds[a["attribute_type"]]: a["unique_id"]
        for a in decoded.attributes
        if a["attribute_type"] in kinds
    }


def test_a_draco_model_equals_its_uncompressed_twin(gl: Any) -> None:
    pos, nor, idx = _twin_source()
    stream = _draco_stream(pos, nor, idx)
    doc = _draco_doc(stream, pos.shape[0], idx.size)
    ext = doc["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]
    ext["attributes"] = _draco_ids(stream)
    from service.render import json_bytes, render_document

    def dump(mesh: dict[str, Any]) -> bytes:
        r = render_document(
            parse_scene({"mesh": mesh, "image": {"width": 32, "height": 32}}), renderer=gl
        )
        return json_bytes(r.vertices) + r.images["final"]

    assert dump({"gltf": doc}) == dump({"gltf": _plain_twin(pos, nor, idx)})


def test_a_quantised_draco_model_is_de_normalised_like_its_plain_twin(gl: Any) -> None:
    """KHR_mesh_quantization inside Draco: SHORT positions, normalized, mean q / 32767 (glTF
    2.0 section 3.11, accessors) whether the values come from a buffer or a Draco stream."""
    pos, nor, idx = _twin_source()
    q = np.round(pos * 32767).astype(np.int16)
    stream = _draco_stream(q.astype(np.float32), nor, idx)
    doc = _draco_doc(stream, pos.shape[0], idx.size)
    doc["accessors"][0].update(componentType=5122, normalized=True)
    ext = doc["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]
    ext["attributes"] = _draco_ids(stream)
    doc["extensionsUsed"].append("KHR_mesh_quantization")
    b = Builder()
    b.mesh(
        [
            {
                "attributes": {
                    "POSITION": b.accessor(q, normalized=True),
                    "NORMAL": b.accessor(nor),
                },
                "indices": b.accessor(idx),
            }
        ]
    )
    b.doc["extensionsUsed"] = ["KHR_mesh_quantization"]
    draco, plain = gltf.from_gltf(doc), gltf.from_gltf(b.gltf())
    np.testing.assert_array_equal(draco.positions, np.maximum(q / 32767.0, -1.0))
    np.testing.assert_array_equal(draco.positions, plain.positions)
    assert np.abs(draco.positions).max() <= 1.0  # not 32767


def quantised_draco_doc() -> dict[str, Any]:
    """The twin sphere as Draco encoders write KHR_mesh_quantization: POSITION stored in the
    stream as 16-bit integers behind a normalized SHORT accessor with its bounds (made once
    by scripts/make_draco_fixture.py with Google's encoder; DracoPy stores floats only)."""
    pos, _, idx = _twin_source()
    stream = (ROOT / "tests" / "data" / "draco" / "sphere_int16.drc").read_bytes()
    doc = _draco_doc(stream, pos.shape[0], idx.size)
    q = np.round(pos * 32767)
    bounds = {"min": q.min(axis=0).tolist(), "max": q.max(axis=0).tolist()}
    doc["accessors"][0].update(componentType=5122, normalized=True, **bounds)
    ext = doc["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]
    ext["attributes"] = {"POSITION": 0, "NORMAL": 1}  # the fixture's unique ids
    doc["extensionsUsed"].append("KHR_mesh_quantization")
    return doc


def test_a_draco_stream_of_16_bit_positions_is_de_normalised_like_its_plain_twin() -> None:
    pos, _, idx = _twin_source()
    q = np.round(pos * 32767).astype(np.int16)
    draco = gltf.from_gltf(quantised_draco_doc())
    np.testing.assert_array_equal(draco.positions, np.maximum(q / 32767.0, -1.0))
    np.testing.assert_array_equal(draco.indices.reshape(-1), idx)


def test_draco_claiming_more_vertices_than_the_limits_is_refused_before_decoding() -> None:
    pos, nor, idx = _twin_source()
    stream = _draco_stream(pos, nor, idx)
    doc = _draco_doc(stream, 10**9, 3 * 10**9)
    tracemalloc.start()
    try:
        with pytest.raises((LimitError, MeshError)):
            gltf.from_gltf(doc, limits=meshes.MeshLimits())
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 * 2**20


def test_a_draco_stream_that_disagrees_with_its_accessors_is_named() -> None:
    pos, nor, idx = _twin_source()
    stream = _draco_stream(pos, nor, idx)
    doc = _draco_doc(stream, pos.shape[0] + 7, idx.size)
    # the header's count is held to the accessor's before the decoder runs
    with pytest.raises(MeshError, match="POSITION accessor says") as exc:
        gltf.from_gltf(doc, limits=meshes.MeshLimits())
    assert exc.value.loc[-1] == "KHR_draco_mesh_compression"


def test_a_truncated_draco_stream_is_named() -> None:
    pos, nor, idx = _twin_source()
    stream = _draco_stream(pos, nor, idx)
    doc = _draco_doc(stream[: len(stream) // 2], pos.shape[0], idx.size)
    with pytest.raises(MeshError, match="cannot be decoded") as exc:
        gltf.from_gltf(doc, limits=meshes.MeshLimits())
    assert exc.value.loc[-1] == "KHR_draco_mesh_compression"


def _meshopt_doc(
    pos: np.ndarray, nor: np.ndarray, idx: np.ndarray, **override: Any
) -> dict[str, Any]:
    import meshoptimizer

    b = Builder()
    packed = [
        (meshoptimizer.encode_vertex_buffer(pos, pos.shape[0], 12), "ATTRIBUTES", 12, pos.shape[0]),
        (meshoptimizer.encode_vertex_buffer(nor, nor.shape[0], 12), "ATTRIBUTES", 12, nor.shape[0]),
        (meshoptimizer.encode_index_sequence(idx, idx.size, pos.shape[0]), "INDICES", 4, idx.size),
    ]
    fallback_views = []
    for blob, mode, stride, count in packed:
        view = b.view(bytes(blob))
        fallback_views.append(
            {
                "buffer": 1,
                "byteLength": count * stride,
                "extensions": {
                    "EXT_meshopt_compression": {
                        "buffer": 0,
                        "byteOffset": b.doc["bufferViews"][view]["byteOffset"],
                        "byteLength": len(blob),
                        "byteStride": stride,
                        "count": count,
                        "mode": mode,
                        **override,
                    }
                },
            }
        )
    b.doc["bufferViews"] = b.doc["bufferViews"] + fallback_views
    first = len(b.doc["bufferViews"]) - 3
    b.doc["accessors"] = [
        {"bufferView": first, "componentType": 5126, "count": pos.shape[0], "type": "VEC3"},
        {"bufferView": first + 1, "componentType": 5126, "count": nor.shape[0], "type": "VEC3"},
        {"bufferView": first + 2, "componentType": 5125, "count": idx.size, "type": "SCALAR"},
    ]
    b.mesh([{"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2}])
    b.doc["extensionsUsed"] = b.doc["extensionsRequired"] = ["EXT_meshopt_compression"]
    doc = b.gltf()
    doc["buffers"].append(
        {"byteLength": 10**6, "extensions": {"EXT_meshopt_compression": {"fallback": True}}}
    )
    return doc


def test_a_meshopt_model_equals_its_uncompressed_twin() -> None:
    pos, nor, idx = _twin_source()
    packed = gltf.from_gltf(_meshopt_doc(pos, nor, idx))
    plain = gltf.from_gltf(_plain_twin(pos, nor, idx))
    for name in ("positions", "normals", "indices"):
        np.testing.assert_array_equal(getattr(packed, name), getattr(plain, name))


def test_a_meshopt_placeholder_buffer_needs_no_fallback_flag() -> None:
    """EXT_meshopt_compression: the buffer the decoded views point into may be a placeholder
    with only byteLength, with or without `fallback`, in a .gltf or beside a .glb's BIN chunk."""
    import base64

    from tests.gltf_builder import pack_glb

    pos, nor, idx = _twin_source()
    plain = gltf.from_gltf(_plain_twin(pos, nor, idx))
    doc = _meshopt_doc(pos, nor, idx)
    doc["buffers"][1] = {"byteLength": 10**6}  # no uri, no fallback flag
    packed = gltf.from_gltf(doc)
    np.testing.assert_array_equal(packed.positions, plain.positions)
    # as a .glb: buffer 0 is the BIN chunk, buffer 1 the placeholder
    blob = base64.b64decode(doc["buffers"][0]["uri"].split(",", 1)[1])
    glb_doc = {**doc, "buffers": [{"byteLength": len(blob)}, {"byteLength": 10**6}]}
    from_glb = gltf.from_glb(pack_glb(glb_doc, blob))
    np.testing.assert_array_equal(from_glb.indices, plain.indices)
    # a uri-less buffer that a plain view reads is still an error, named
    doc["bufferViews"][0]["buffer"] = 1
    with pytest.raises(MeshError, match="no uri") as exc:
        gltf.from_gltf(doc)
    assert exc.value.loc[-2:] == ("buffers", 1)


def _meshopt_filtered(
    words: np.ndarray, stride: int, filt: str, acc: dict[str, Any], b: Builder | None = None
) -> dict[str, Any]:
    """A triangle whose POSITION view is one EXT_meshopt_compression ATTRIBUTES stream of
    `words` (stride bytes a vertex) under `filt`, read through accessor fields `acc`; the
    decoded data goes to a placeholder buffer with only byteLength. Given a builder `b`, the
    accessor is appended to its own and `b` makes the rest of the file."""
    import meshoptimizer

    given = b is not None
    b = b or Builder()
    n = words.shape[0]
    blob = bytes(meshoptimizer.encode_vertex_buffer(words, n, stride))
    view = b.view(blob)
    b.doc["bufferViews"].append(
        {
            "buffer": 1,
            "byteLength": n * stride,
            "byteStride": stride,
            "extensions": {
                "EXT_meshopt_compression": {
                    "buffer": 0, "byteOffset": b.doc["bufferViews"][view]["byteOffset"],
                    "byteLength": len(blob), "byteStride": stride, "count": n,
                    "mode": "ATTRIBUTES", "filter": filt,
                }
            },
        }
    )  # fmt: skip
    b.doc["accessors"].append({"bufferView": len(b.doc["bufferViews"]) - 1, "count": n, **acc})
    if not given:
        b.mesh([{"attributes": {"POSITION": 0}}])
    b.doc["extensionsUsed"] = b.doc["extensionsRequired"] = ["EXT_meshopt_compression"]
    doc = b.gltf()
    doc["buffers"].append({"byteLength": n * stride})
    return doc


def test_the_meshopt_exponential_filter_decodes_as_the_extension_says() -> None:
    """EXPONENTIAL: each 32-bit word holds a signed 8-bit exponent e above a signed 24-bit
    mantissa m, and decodes to m * 2^e (the extension's filter section)."""
    m = np.array([[3, -5, 7], [1 << 20, -(1 << 22), 0], [12345, 2, -1]], dtype=np.int64)
    e = np.array([[-2, 0, 1], [-20, -22, 0], [-10, 3, -1]], dtype=np.int64)
    words = ((e & 0xFF) << 24 | (m & 0xFFFFFF)).astype(np.uint32)
    doc = _meshopt_filtered(words, 12, "EXPONENTIAL", {"componentType": 5126, "type": "VEC3"})
    got = gltf.from_gltf(doc).positions
    np.testing.assert_array_equal(got, m * np.power(2.0, e))


def _octahedral(v: np.ndarray, k: int) -> np.ndarray:
    """Unit vectors in the octahedral encoding the filter expects: x, y as signed normalised
    k-bit integers, then 1.0 as one (the extension's filter 1 input), then 0."""
    one = (1 << (k - 1)) - 1
    p = v / np.abs(v).sum(axis=1, keepdims=True)
    x, y = p[:, 0].copy(), p[:, 1].copy()
    under = p[:, 2] < 0  # the lower hemisphere folds out over the diagonals
    x[under], y[under] = (
        (1 - np.abs(p[under, 1])) * np.sign(p[under, 0]),
        (1 - np.abs(p[under, 0])) * np.sign(p[under, 1]),
    )
    return np.stack([np.round(x * one), np.round(y * one), np.full(len(v), one), 0 * x], 1)


def _octahedral_decoded(words: np.ndarray, top: float) -> np.ndarray:
    """The extension's filter 1 decode, as its listing writes it, then read as glTF
    normalised integers (c / top)."""
    one = words[:, 2].astype(float)
    x, y = words[:, 0] / one, words[:, 1] / one
    z = 1.0 - np.abs(x) - np.abs(y)
    t = np.minimum(z, 0.0)
    x, y = x - np.copysign(t, x), y - np.copysign(t, y)
    length = np.sqrt(x * x + y * y + z * z)
    return np.round(np.stack([x, y, z], 1) / length[:, None] * top) / top


@pytest.mark.parametrize(("stride", "k"), [(4, 8), (8, 12), (8, 16)])
def test_the_meshopt_octahedral_filter_decodes_normals_as_the_extension_says(
    stride: int, k: int
) -> None:
    """OCTAHEDRAL on NORMAL (KHR_mesh_quantization's normalized BYTE or SHORT normals), both
    hemispheres, K below the component size included; the spec allows one unit in the last
    place of the decoded integers."""
    rng = np.random.default_rng(k)
    v = rng.normal(size=(6, 3))
    v[:3, 2] = -np.abs(v[:3, 2])  # three in the lower hemisphere
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    dtype, ctype, top = (np.int8, 5120, 127.0) if stride == 4 else (np.int16, 5122, 32767.0)
    words = _octahedral(v, k).astype(dtype)
    b = Builder()
    b.accessor(rng.normal(size=(6, 3)).astype(np.float32))  # accessor 0: POSITION
    ref = {"componentType": ctype, "normalized": True, "type": "VEC3"}
    doc = _meshopt_filtered(words, stride, "OCTAHEDRAL", ref, b)
    doc["meshes"] = [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}}]}]
    doc["nodes"] = [{"mesh": 0}]
    doc["scenes"] = [{"nodes": [0]}]
    doc["extensionsUsed"].append("KHR_mesh_quantization")
    got = gltf.from_gltf(doc).normals
    want = _octahedral_decoded(words, top)
    want /= np.linalg.norm(want, axis=1, keepdims=True)  # the loader renormalises normals
    np.testing.assert_allclose(got, want, atol=1.5 / top)
    # and the encoding was faithful: the normals are the vectors encoded, to its precision
    np.testing.assert_allclose(got, v, atol=4.0 / (1 << (k - 1)))


def test_the_meshopt_quaternion_filter_decodes_instance_rotations_as_the_extension_says() -> None:
    """QUATERNION on EXT_mesh_gpu_instancing's ROTATION (normalized SHORT VEC4): three
    components scaled by sqrt(2), the largest left out and named by the last component's low
    two bits, which with `| 3` also encode 1.0 (the extension's filter 2)."""
    rng = np.random.default_rng(2)
    q = rng.normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    big = np.argmax(np.abs(q), axis=1)
    q *= np.sign(q[np.arange(5), big])[:, None]  # the largest positive (double cover)
    k = 12
    one = (1 << (k - 1)) - 1
    words = np.zeros((5, 4), np.int16)
    for i in range(5):
        rest = [q[i, (big[i] + j) % 4] for j in (1, 2, 3)]
        words[i, :3] = np.round(np.asarray(rest) * math.sqrt(2) * one)
        words[i, 3] = (one & ~3) | big[i]
    # the spec's decode, as its listing writes it, then read as normalised shorts
    decoded = np.zeros((5, 4))
    for i, w in enumerate(words.astype(int)):
        scale = 1 / math.sqrt(2) / (w[3] | 3)
        x, y, z = w[0] * scale, w[1] * scale, w[2] * scale
        r = math.sqrt(max(0.0, 1 - x * x - y * y - z * z))
        m = w[3] & 3
        for j, c in ((1, x), (2, y), (3, z), (0, r)):
            decoded[i, (m + j) % 4] = round(c * 32767) / 32767
    np.testing.assert_allclose(decoded, q, atol=2.0 / one)  # the encoding is faithful
    b = Builder()
    b.accessor(TRI)  # accessor 0: the triangle
    ref = {"componentType": 5122, "normalized": True, "type": "VEC4"}
    doc = _meshopt_filtered(words, 8, "QUATERNION", ref, b)
    inst = {"EXT_mesh_gpu_instancing": {"attributes": {"ROTATION": 1}}}
    doc["meshes"] = [{"primitives": [{"attributes": {"POSITION": 0}}]}]
    doc["nodes"] = [{"mesh": 0, "extensions": inst}]
    doc["scenes"] = [{"nodes": [0]}]
    doc["extensionsUsed"] += ["KHR_mesh_quantization", "EXT_mesh_gpu_instancing"]
    got = gltf.from_gltf(doc).positions.reshape(5, 3, 3)
    for i in range(5):
        want = TRI.astype(float) @ spec_rotation(decoded[i]).T
        np.testing.assert_allclose(got[i], want, atol=3.0 / 32767)


def test_meshopt_claiming_more_than_the_limits_is_refused() -> None:
    pos, nor, idx = _twin_source()
    doc = _meshopt_doc(pos, nor, idx, count=10**8)
    with pytest.raises(MeshError) as exc:
        gltf.from_gltf(doc, limits=meshes.MeshLimits())
    assert exc.value.loc[-1] == "count"


def test_truncated_meshopt_data_is_named() -> None:
    pos, nor, idx = _twin_source()
    doc = _meshopt_doc(pos, nor, idx)
    doc["bufferViews"][3]["extensions"]["EXT_meshopt_compression"]["byteLength"] = 20
    with pytest.raises(MeshError, match="cannot be decoded") as exc:
        gltf.from_gltf(doc, limits=meshes.MeshLimits())
    assert exc.value.loc[-1] == "EXT_meshopt_compression"
