"""glTF as artists ship it: materials, morph targets, skins, animation, instancing, mirrored
nodes, mixed primitive modes, cameras, placement (compression: tests/test_gltf_compression.py). Every model is byte-built here, and every expected
value is computed in the test from the glTF 2.0 rules, not read back from the loader."""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np
import pytest
from PIL import Image

from renderer import gltf
from renderer import mesh as meshes
from renderer.errors import LimitError, MeshError, SceneError
from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from tests.gltf_builder import TRI, Builder, spec_rotation
from tests.helpers import toonlit
from tests.test_gltf_compression import (
    _draco_doc,
    _draco_ids,
    _draco_stream,
    _meshopt_doc,
    _twin_source,
)

SQUARE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float32)
SQUARE_IDX = np.array([0, 1, 2, 0, 2, 3], dtype=np.uint16)


def srgb(x: float) -> float:
    return 12.92 * x if x <= 0.0031308 else 1.055 * x ** (1 / 2.4) - 0.055


def byte(x: float) -> int:
    return math.floor(min(max(x, 0.0), 1.0) * 255 + 0.5)


def _quat(axis: tuple[float, float, float], degrees: float) -> list[float]:
    h = math.radians(degrees) / 2
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return [*(a * math.sin(h)).tolist(), math.cos(h)]


# ----------------------------------------------------------------------------------- materials


def _two_materials(second_alpha: str = "OPAQUE") -> Builder:
    b = Builder()
    b.doc["materials"] = [
        {"pbrMetallicRoughness": {"baseColorFactor": [1.0, 0.2, 0.0, 1.0]}},
        {
            "pbrMetallicRoughness": {"baseColorFactor": [0.0, 0.5, 1.0, 0.5]},
            "alphaMode": second_alpha,
        },
    ]
    left = b.accessor(SQUARE - np.float32([1.2, 0.5, 0]))
    right = b.accessor(SQUARE + np.float32([0.2, -0.5, 0]))
    idx = b.accessor(SQUARE_IDX)
    b.mesh(
        [
            {"attributes": {"POSITION": left}, "indices": idx, "material": 0},
            {"attributes": {"POSITION": right}, "indices": idx, "material": 1},
        ]
    )
    return b


def _material_scene(mesh: dict[str, Any], **extra: Any) -> dict[str, Any]:
    return {
        "mesh": mesh,
        "image": {"width": 64, "height": 32},
        "channels": {
            "color0": {"lighting": False, "material_source": "gltf"},
            "alpha0": {"material_source": "gltf"},
        },
        **extra,
    }


def test_each_primitive_gets_its_material_colour_srgb_encoded() -> None:
    b = _two_materials("BLEND")  # which keeps the factor's alpha
    scene = to_render_scene(parse_scene(_material_scene({"gltf": b.gltf()})))
    colours = scene.mesh.colors0
    assert colours is not None
    want0 = [byte(srgb(1.0)), byte(srgb(0.2)), byte(srgb(0.0)), 255]
    want1 = [byte(srgb(0.0)), byte(srgb(0.5)), byte(srgb(1.0)), byte(0.5)]
    assert colours[:4].tolist() == [want0] * 4
    assert colours[4:].tolist() == [want1] * 4
    assert want0 != want1


def test_material_colours_times_color0() -> None:
    b = Builder()
    b.doc["materials"] = [
        {"pbrMetallicRoughness": {"baseColorFactor": [0.5, 1.0, 1.0, 1.0]}, "alphaMode": "MASK"}
    ]
    col = np.array([[0.5, 0.25, 1.0, 0.5]] * 3, dtype=np.float32)
    b.mesh(
        [{"attributes": {"POSITION": b.accessor(TRI), "COLOR_0": b.accessor(col)}, "material": 0}]
    )
    scene = to_render_scene(parse_scene(_material_scene({"gltf": b.gltf()})))
    expected = [byte(srgb(0.25)), byte(srgb(0.25)), byte(srgb(1.0)), byte(0.5)]
    assert scene.mesh.colors0 is not None
    assert scene.mesh.colors0.tolist() == [expected] * 3


def test_an_opaque_material_ignores_its_alpha() -> None:
    """glTF 2.0 section 3.9.4: OPAQUE ignores the factor's, COLOR_0's and the texture's alpha;
    MASK and BLEND keep them (so one scene routes material alpha for those only)."""
    for mode, want in (("OPAQUE", 255), ("BLEND", byte(0.25))):
        b = Builder()
        b.doc["materials"] = [
            {"pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 0.5]}, "alphaMode": mode}
        ]
        col = np.array([[1.0, 1.0, 1.0, 0.5]] * 3, dtype=np.float32)
        b.mesh(
            [
                {
                    "attributes": {"POSITION": b.accessor(TRI), "COLOR_0": b.accessor(col)},
                    "material": 0,
                }
            ]
        )
        scene = to_render_scene(parse_scene(_material_scene({"gltf": b.gltf()})))
        assert scene.mesh.colors0 is not None
        assert scene.mesh.colors0[:, 3].tolist() == [want] * 3, mode


def _red_to_green_line(**extra: Any) -> dict[str, Any]:
    """A thin quad red at its left end and green at its right (COLOR_0), seen whole across 65
    pixels, its material colour routed to pair 0."""
    b = Builder()
    line = np.array([[-1, -0.1, 0], [1, -0.1, 0], [1, 0.1, 0], [-1, 0.1, 0]], dtype=np.float32)
    col = np.array([[1, 0, 0, 1], [0, 1, 0, 1], [0, 1, 0, 1], [1, 0, 0, 1]], dtype=np.float32)
    b.mesh([{"attributes": {"POSITION": b.accessor(line), "COLOR_0": b.accessor(col)},
             "indices": b.accessor(np.array([0, 1, 2, 0, 2, 3], dtype=np.uint32))}])  # fmt: skip
    doc = _material_scene(
        {"gltf": b.gltf()},
        camera={"eye": [0, 0, 3], "projection": "orthographic", "ortho_height": 0.25},
        image={"width": 65, "height": 9, "background": [0, 0, 0, 255]},
        **extra,
    )
    return doc


def test_material_colours_are_interpolated_in_linear_light(gl: Any) -> None:
    """glTF interpolates vertex colours in linear light: halfway between a red and a green
    vertex the colour is the sRGB encoding of (0.5, 0.5, 0) in linear light, 188 each, not the
    128 of interpolating the encoded values."""
    doc = _red_to_green_line()
    img = np.asarray(gl.render(to_render_scene(parse_scene(doc))).images["final"]).astype(int)
    mid = img[4, 32, :3]
    want = byte(srgb(0.5))
    assert abs(mid[0] - want) <= 2 and abs(mid[1] - want) <= 2 and mid[2] == 0, mid.tolist()


@pytest.mark.parametrize("accuracy", ["hardware", "reference", "fast"])
def test_material_colours_are_interpolated_in_linear_light_at_the_pixel_rate(
    gl: Any, accuracy: str
) -> None:
    """The pixel rate lights each fragment with the material colour interpolated in linear
    light too (its sRGB encoding, 8 bits in the rounding tiers), in every tier: lit by an
    ambient of white, halfway between red and green it is 188, 188, 0."""
    doc = _red_to_green_line(accuracy=accuracy, lighting_rate="pixel")
    # lit: no lights, an ambient of white, so the channel's colour is the material's
    doc["channels"]["color0"] = {"lighting": True, "material_source": "gltf", "lights": []}
    doc["registers"] = {"ambient0": [255, 255, 255, 255]}
    img = np.asarray(gl.render(to_render_scene(parse_scene(doc))).images["final"]).astype(int)
    row = img[4, :, :3]
    want = byte(srgb(0.5))
    assert abs(row[32, 0] - want) <= 2 and abs(row[32, 1] - want) <= 2, row[32].tolist()
    assert row[32, 2] == 0
    # every pixel along the line encodes a linear mix (1 - t, t, 0): decoded, R + G = 1
    # (interpolating the encoded values instead gives 0.43 halfway)
    inner = row[4:-4, :2] / 255.0
    linear = np.where(inner <= 0.04045, inner / 12.92, ((inner + 0.055) / 1.055) ** 2.4)
    assert np.abs(linear.sum(axis=1) - 1.0).max() < 0.03, linear.sum(axis=1).round(3).tolist()


def test_material_colours_render_per_primitive(gl: Any) -> None:
    b = _two_materials()
    scene = to_render_scene(
        parse_scene(
            _material_scene(
                {"gltf": b.gltf()},
                camera={"eye": [0, 0, 3], "projection": "orthographic", "ortho_height": 1.2},
                image={"width": 64, "height": 32, "background": [0, 0, 0, 255]},
            )
        )
    )
    img = np.asarray(gl.render(scene).images["final"])
    left, right = img[16, 12], img[16, 52]
    assert left[:3].tolist() == [255, byte(srgb(0.2)), 0]
    assert right[:3].tolist() == [0, byte(srgb(0.5)), 255]


def test_gltf_material_source_and_the_same_pairs_vertex_colour_is_refused() -> None:
    doc = _material_scene({"gltf": _two_materials().gltf()})
    doc["channels"]["alpha0"] = {"material_source": "vertex"}
    with pytest.raises(SceneError) as exc:
        to_render_scene(parse_scene(doc))
    assert exc.value.loc == ("channels", "alpha0", "material_source")


def test_a_scene_without_gltf_materials_keeps_its_mesh() -> None:
    doc = {"mesh": {"gltf": _two_materials().gltf()}}
    scene = to_render_scene(parse_scene(doc))
    assert scene.mesh.colors0 is None and scene.mesh.material_colors is None


def test_the_milk_truck_parts_get_their_own_colours(assets: Any) -> None:
    data = (assets / "CesiumMilkTruck.glb").read_bytes()
    m = gltf.from_glb(data, options=gltf.GltfOptions(material_colors=True))
    assert m.material_colors is not None
    distinct = {tuple(c) for c in m.material_colors.tolist()}
    # truck and wheels: white factor (their colour is in their textures); glass; window trim
    glass = (0, byte(srgb(0.04050629958510399)), byte(srgb(0.021240700036287308)), 255)
    trim = (byte(srgb(0.064)),) * 3 + (255,)
    assert {(255, 255, 255, 255), glass, trim} <= distinct


# ------------------------------------------------------------------------------------ morphing


def _morph_model(mesh_weights: list[float] | None, node_weights: list[float] | None) -> Builder:
    b = Builder()
    d0 = np.array([[0, 0, 1]] * 3, dtype=np.float32)
    d1 = np.array([[1, 0, 0]] * 3, dtype=np.float32)
    prim = {
        "attributes": {"POSITION": b.accessor(TRI)},
        "targets": [{"POSITION": b.accessor(d0)}, {"POSITION": b.accessor(d1)}],
    }
    b.mesh([prim], node={"weights": node_weights} if node_weights else None)
    if mesh_weights is not None:
        b.doc["meshes"][0]["weights"] = mesh_weights
    return b


def test_morph_targets_use_the_mesh_default_weights() -> None:
    m = gltf.from_gltf(_morph_model([0.5, 0.25], None).gltf())
    np.testing.assert_allclose(m.positions, TRI + np.array([0.25, 0.0, 0.5]))


def test_node_weights_win_over_the_mesh_weights() -> None:
    m = gltf.from_gltf(_morph_model([0.5, 0.25], [1.0, 0.0]).gltf())
    np.testing.assert_allclose(m.positions, TRI + np.array([0.0, 0.0, 1.0]))


def test_the_scene_overrides_morph_weights() -> None:
    doc = {"mesh": {"gltf": _morph_model([0.5, 0.25], None).gltf(), "morph_weights": {"0": [0, 2]}}}
    scene = to_render_scene(parse_scene(doc))
    np.testing.assert_allclose(scene.mesh.positions, TRI + np.array([2.0, 0.0, 0.0]))


def test_morph_weights_of_the_wrong_length_or_mesh_are_named() -> None:
    g = _morph_model(None, None).gltf()
    with pytest.raises(MeshError) as exc:
        gltf.from_gltf(g, options=gltf.GltfOptions(morph_weights={0: (1.0,)}))
    assert exc.value.loc == ("mesh", "morph_weights", "0")
    with pytest.raises(MeshError) as exc:
        gltf.from_gltf(g, options=gltf.GltfOptions(morph_weights={3: (1.0, 0.0)}))
    assert exc.value.loc == ("mesh", "morph_weights", "3")


def test_morph_normals_are_renormalised() -> None:
    b = Builder()
    n = np.array([[0, 0, 1]] * 3, dtype=np.float32)
    dn = np.array([[1, 0, -1]] * 3, dtype=np.float32)
    prim = {
        "attributes": {"POSITION": b.accessor(TRI), "NORMAL": b.accessor(n)},
        "targets": [{"NORMAL": b.accessor(dn)}],
    }
    b.mesh([prim])
    b.doc["meshes"][0]["weights"] = [1.0]
    m = gltf.from_gltf(b.gltf())
    np.testing.assert_allclose(m.normals, [[1.0, 0.0, 0.0]] * 3, atol=1e-12)


# -------------------------------------------------------------------------------------- skins


def _bent_arm(angle: float = 90.0) -> Builder:
    """A column of vertices along +y, from 0 to 2; joint 0 at the origin, joint 1 at y = 1
    turned `angle` degrees about +z. Vertices above y = 1 follow joint 1."""
    b = Builder()
    ys = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    pos = np.stack([np.zeros(5), ys, np.zeros(5)], -1).astype(np.float32)
    pos = np.concatenate([pos, pos + np.float32([0.1, 0, 0])])
    n = pos.shape[0]
    joints = np.zeros((n, 4), dtype=np.uint8)
    weights = np.zeros((n, 4), dtype=np.float32)
    above = pos[:, 1] > 1.0
    joints[above, 0] = 1
    weights[:, 0] = 1.0
    tri = np.array([0, 1, 6, 1, 2, 7, 2, 3, 8, 3, 4, 9], dtype=np.uint16)
    ibm = np.stack([np.eye(4), np.eye(4)]).astype(np.float32)
    ibm[1, 1, 3] = -1.0  # translate(0, -1, 0), row-major ...
    ibm_col = np.ascontiguousarray(ibm.transpose(0, 2, 1)).reshape(2, 16)  # ... column-major
    prim = {
        "attributes": {
            "POSITION": b.accessor(pos),
            "JOINTS_0": b.accessor(joints),
            "WEIGHTS_0": b.accessor(weights),
        },
        "indices": b.accessor(tri),
    }
    b.mesh([prim], node={"skin": 0, "translation": [50.0, 0.0, 0.0]})  # ignored: skinned
    b.doc["nodes"].append({"children": [2]})  # joint 0 (node 1)
    b.doc["nodes"].append({"translation": [0.0, 1.0, 0.0], "rotation": _quat((0, 0, 1), angle)})
    b.doc["scenes"][0]["nodes"].append(1)
    ibm_acc = b.accessor(ibm_col.reshape(-1).astype(np.float32))
    b.doc["accessors"][ibm_acc].update({"count": 2, "type": "MAT4"})
    b.doc["skins"] = [{"joints": [1, 2], "inverseBindMatrices": ibm_acc}]
    return b


def test_a_two_joint_skin_bends_90_degrees() -> None:
    m = gltf.from_gltf(_bent_arm().gltf())
    ys = [0.0, 0.5, 1.0, 1.5, 2.0]
    rest = [(0.0, y) for y in ys] + [(0.1, y) for y in ys]
    # independently: a point above the elbow turns 90 degrees about (0, 1, 0):
    # (x, y - 1) -> (-(y - 1), x), then back up by 1; the node's own translation is ignored
    want = [(-(y - 1.0), 1.0 + x, 0.0) if y > 1.0 else (x, y, 0.0) for x, y in rest]
    np.testing.assert_allclose(m.positions, want, atol=1e-6)


def test_skinned_normals_follow_the_joint() -> None:
    b = _bent_arm()
    n = np.tile(np.float32([1, 0, 0]), (10, 1))
    b.doc["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = b.accessor(n)
    m = gltf.from_gltf(b.gltf())
    ys = np.tile([0, 0.5, 1, 1.5, 2], 2)
    np.testing.assert_allclose(m.normals[ys > 1], [[0, 1, 0]] * int((ys > 1).sum()), atol=1e-6)
    np.testing.assert_allclose(m.normals[ys <= 1], [[1, 0, 0]] * int((ys <= 1).sum()), atol=1e-6)


def test_skin_weights_summing_to_half_are_renormalised_as_viewers_do() -> None:
    """Weights summing to 0.5 (a validator error common in published files): divided by their
    sum on load, so the arm bends as with weights of 1, with a warning naming the primitive;
    all-zero weights follow the skin's first joint."""
    want = gltf.from_gltf(_bent_arm().gltf()).positions
    b = _bent_arm()
    prim = b.doc["meshes"][0]["primitives"][0]
    half = np.zeros((10, 4), dtype=np.float32)
    half[:, 0] = half[:, 1] = 0.25  # twice the vertex's own joint, a quarter each
    joints = np.zeros((10, 4), dtype=np.uint8)
    joints[3:5, :2] = 1
    joints[8:, :2] = 1
    prim["attributes"]["JOINTS_0"] = b.accessor(joints)
    prim["attributes"]["WEIGHTS_0"] = b.accessor(half)
    m = gltf.from_gltf(b.gltf())
    np.testing.assert_allclose(m.positions, want, atol=1e-6)
    assert any("renormalised" in w and "meshes.0.primitives.0" in w for w in m.warnings)
    # all zero: the first joint (the root, at rest here), so the vertex stays where it is
    zero = np.zeros((10, 4), dtype=np.float32)
    zero[:, 0] = 1.0
    zero[9] = 0.0
    prim["attributes"]["WEIGHTS_0"] = b.accessor(zero)
    m = gltf.from_gltf(b.gltf())
    np.testing.assert_allclose(m.positions[9], [0.1, 2.0, 0.0], atol=1e-6)
    assert any("bound to the skin's first joint" in w for w in m.warnings)


def test_a_skin_joint_index_beyond_the_skin_is_named() -> None:
    b = _bent_arm()
    b.doc["skins"][0]["joints"] = [1]
    b.doc["skins"][0].pop("inverseBindMatrices")
    with pytest.raises(MeshError) as exc:
        gltf.from_gltf(b.gltf())
    assert exc.value.loc[-1] == "JOINTS_0"


# ---------------------------------------------------------------------------------- animation


def _animated(interpolation: str, path: str = "translation") -> Builder:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    times = np.array([0.0, 1.0, 3.0], dtype=np.float32)
    if path == "translation":
        keys = np.array([[0, 0, 0], [2, 0, 0], [2, 4, 0]], dtype=np.float32)
        if interpolation == "CUBICSPLINE":
            tangents = np.array([[1, 0, 0], [0, 2, 0], [0, 0, 0]], dtype=np.float32)
            keys = np.stack([-tangents, keys, tangents], 1).reshape(-1, 3)
    else:
        keys = np.array(
            [_quat((0, 1, 0), 0), _quat((0, 1, 0), 90), _quat((0, 1, 0), 90)], dtype=np.float32
        )
    b.doc["animations"] = [
        {
            "samplers": [
                {
                    "input": b.accessor(times),
                    "output": b.accessor(keys),
                    "interpolation": interpolation,
                }
            ],
            "channels": [{"sampler": 0, "target": {"node": 0, "path": path}}],
        }
    ]
    return b


def _offset(b: Builder, time: float) -> np.ndarray:
    m = gltf.from_gltf(b.gltf(), options=gltf.GltfOptions(animation=(0, time)))
    return m.positions[0] - TRI[0]


def test_animation_step_holds_the_last_key() -> None:
    np.testing.assert_allclose(_offset(_animated("STEP"), 0.5), [0, 0, 0])
    np.testing.assert_allclose(_offset(_animated("STEP"), 2.0), [2, 0, 0])


def test_animation_linear_interpolates_between_keys() -> None:
    np.testing.assert_allclose(_offset(_animated("LINEAR"), 0.25), [0.5, 0, 0], atol=1e-9)
    np.testing.assert_allclose(_offset(_animated("LINEAR"), 2.0), [2, 2, 0], atol=1e-9)


def test_animation_cubic_spline_follows_hermite() -> None:
    # keys 1 -> 3 s (dt 2): v0 (2,0,0) out-tangent b0 (0,2,0); v1 (2,4,0) in-tangent a1 -(0,0,0)
    s = 0.5
    h00, h10, h01, h11 = (
        2 * s**3 - 3 * s**2 + 1,
        s**3 - 2 * s**2 + s,
        -2 * s**3 + 3 * s**2,
        s**3 - s**2,
    )
    want = h00 * np.array([2, 0, 0]) + h10 * 2 * np.array([0, 2, 0]) + h01 * np.array([2, 4, 0])
    want = want + h11 * 2 * np.array([0, 0, 0])
    np.testing.assert_allclose(_offset(_animated("CUBICSPLINE"), 2.0), want, atol=1e-6)


def test_animation_rotation_slerps() -> None:
    m = gltf.from_gltf(
        _animated("LINEAR", "rotation").gltf(), options=gltf.GltfOptions(animation=(0, 0.5))
    )
    # 45 degrees about +y takes (1, 0, 0) to (cos 45, 0, -sin 45)
    np.testing.assert_allclose(m.positions[1], [math.sqrt(0.5), 0, -math.sqrt(0.5)], atol=1e-6)


def test_animation_time_is_clamped_with_a_warning() -> None:
    m = gltf.from_gltf(_animated("LINEAR").gltf(), options=gltf.GltfOptions(animation=(0, 9.0)))
    np.testing.assert_allclose(m.positions[0] - TRI[0], [2, 4, 0], atol=1e-9)
    assert any("clamped to 3" in w for w in m.warnings)


def test_a_missing_animation_is_named() -> None:
    doc = {"mesh": {"gltf": _animated("LINEAR").gltf()}, "animation": {"index": 4, "time": 0}}
    with pytest.raises(SceneError) as exc:
        to_render_scene(parse_scene(doc))
    assert exc.value.loc == ("animation", "index")


def test_an_unsampled_animation_is_a_warning() -> None:
    m = gltf.from_gltf(_animated("LINEAR").gltf())
    assert any("animation" in w for w in m.warnings)


# --------------------------------------------------------------------------- geometry features


def _cube_doc(node: dict[str, Any] | None = None) -> dict[str, Any]:
    from renderer import builtins

    cube = builtins.builtin("cube", 0)
    b = Builder()
    b.mesh(
        [
            {
                "attributes": {"POSITION": b.accessor(cube.positions.astype(np.float32))},
                "indices": b.accessor(cube.indices.reshape(-1).astype(np.uint16)),
            }
        ],
        node=node,
    )
    return b.gltf()


def test_a_mirrored_node_keeps_faces_outward() -> None:
    m = gltf.from_gltf(_cube_doc({"scale": [-1.0, 1.0, 1.0]}))
    tri = m.positions[m.indices]
    face = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    centre = tri.mean(axis=1)
    # on a cube centred at the origin every outward face normal points away from the centre
    assert (np.einsum("ij,ij->i", face, centre) > 0).all()
    assert (np.einsum("ij,ij->i", m.normals, m.positions) > 0).all()


def test_a_mirrored_node_under_cull_back_draws_its_visible_side(gl: Any) -> None:
    def coverage(node: dict[str, Any] | None) -> int:
        doc = {
            "mesh": {"gltf": _cube_doc(node)},
            "camera": {"eye": [2.0, 1.5, 3.0]},
            "image": {"width": 48, "height": 48, "cull": "back"},
        }
        img = np.asarray(gl.render(to_render_scene(parse_scene(doc))).images["final"])
        return int((img[..., 3] > 0).sum())

    plain, mirrored = coverage(None), coverage({"scale": [-1.0, 1.0, 1.0]})
    assert plain > 200
    assert mirrored == plain  # a cube mirrored in x covers the same pixels


def test_instancing_places_every_instance() -> None:
    b = Builder()
    t = np.array([[0, 0, 0], [5, 0, 0], [0, 5, 0]], dtype=np.float32)
    s = np.array([[1, 1, 1], [2, 2, 2], [1, 1, 1]], dtype=np.float32)
    b.mesh(
        [{"attributes": {"POSITION": b.accessor(TRI)}}],
        node={
            "translation": [0.0, 0.0, 1.0],
            "extensions": {
                "EXT_mesh_gpu_instancing": {
                    "attributes": {"TRANSLATION": b.accessor(t), "SCALE": b.accessor(s)}
                }
            },
        },
    )
    m = gltf.from_gltf(b.gltf())
    assert m.vertex_count == 9 and m.triangle_count == 3
    for k in range(3):
        np.testing.assert_allclose(m.positions[3 * k : 3 * k + 3], TRI * s[k] + t[k] + [0, 0, 1])


def test_instancing_beyond_the_limits_is_refused_before_it_is_built() -> None:
    b = Builder()
    b.mesh(
        [{"attributes": {"POSITION": b.accessor(TRI)}}],
        node={
            "extensions": {
                "EXT_mesh_gpu_instancing": {
                    "attributes": {"TRANSLATION": b.accessor(np.zeros((50, 3), np.float32))}
                }
            }
        },
    )
    with pytest.raises(LimitError):
        gltf.from_gltf(b.gltf(), limits=meshes.MeshLimits(max_vertices=100))


def _mixed_modes() -> Builder:
    b = Builder()
    b.mesh(
        [
            {
                "attributes": {"POSITION": b.accessor(TRI)},
                "mode": 1,
                "indices": b.accessor(np.array([0, 1, 1, 2], np.uint16)),
            },
            {"attributes": {"POSITION": b.accessor(TRI + np.float32([2, 0, 0]))}},
            {"attributes": {"POSITION": b.accessor(TRI + np.float32([4, 0, 0]))}, "mode": 0},
            {"attributes": {"POSITION": b.accessor(SQUARE + np.float32([0, 2, 0]))}, "mode": 2},
        ]
    )
    return b


def test_triangles_lines_and_points_keep_every_vertex_in_glTF_order() -> None:
    m = gltf.from_gltf(_mixed_modes().gltf())
    assert m.vertex_count == 13  # 3 line vertices, 3 triangle vertices, 3 points, 4 loop vertices
    np.testing.assert_allclose(m.positions[3:6], TRI + np.array([2, 0, 0]))
    assert m.indices.tolist() == [[3, 4, 5]]
    assert m.lines is not None and m.points is not None
    # the line list, then the loop closed back to its first vertex
    assert m.lines.tolist() == [[0, 1], [1, 2], [9, 10], [10, 11], [11, 12], [12, 9]]
    assert m.points.tolist() == [6, 7, 8]
    assert (m.normals[m.points] == 0).all()  # no NORMAL: the zero normal, lit by ambient


@pytest.mark.parametrize(
    ("accuracy", "rate"), [("hardware", "vertex"), ("reference", "vertex"), ("reference", "pixel")]
)
def test_points_and_lines_are_drawn_lit(gl: Any, accuracy: str, rate: str) -> None:
    doc = {
        "mesh": {"gltf": _mixed_modes().gltf()},
        "camera": {"eye": [2.5, 1.5, 6], "target": [2.5, 1.5, 0]},
        "image": {"width": 96, "height": 64, "background": [0, 0, 0, 255]},
        "registers": {"ambient0": [200, 100, 50, 255]},
        "accuracy": accuracy,
        "lighting_rate": rate,
    }
    scene = to_render_scene(parse_scene(doc))
    frame = gl.render(scene)
    img = np.asarray(frame.images["final"])
    from renderer import gx

    lit = img[..., :3].sum(axis=2) > 0
    # zero normals: the ambient term alone, through the 8-bit rules (the CPU reference's value)
    ambient = gx.evaluate(scene).channels["color0"].out[6].tolist()
    drawn = img[lit][:, :3]
    assert (drawn == ambient).all(axis=1).sum() > 20

    def pixel_of(p: np.ndarray) -> tuple[int, int]:
        c = scene.camera.projection @ scene.camera.view @ np.array([*p, 1.0])
        x, y = c[:2] / c[3]
        return int((1 - y) / 2 * 64), int((x + 1) / 2 * 96)

    for corner in (np.array([0.5, 2.0, 0.0]), np.array([1.0, 2.5, 0.0])):  # on the loop's edges
        r, c = pixel_of(corner)
        assert lit[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2].any(), corner
    if frame.vertices is not None:
        assert frame.vertices.position_eye.shape[0] == 13


def test_a_model_of_points_only_renders(gl: Any) -> None:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(SQUARE)}, "mode": 0}])
    scene = to_render_scene(
        parse_scene({"mesh": {"gltf": b.gltf()}, "image": {"width": 32, "height": 32}})
    )
    img = np.asarray(gl.render(scene).images["final"])
    assert 1 <= int((img[..., 3] > 0).sum()) <= 16


def test_a_textured_point_cloud_samples_its_base_colour_texture(gl: Any) -> None:
    """Points of a material with a base-colour texture take its colour (here a 2x2 red image)
    like triangles do, not the white of the material slot's placeholder."""
    b = _textured_quads()
    uv = np.array([[0.5, 0.5]] * 4, dtype=np.float32)
    b.doc["meshes"][0]["primitives"] = [
        {
            "attributes": {
                "POSITION": b.accessor(SQUARE * np.float32([0.8, 0.8, 1])),
                "TEXCOORD_0": b.accessor(uv),
            },
            "mode": 0,
            "material": 0,
        }
    ]
    scene = to_render_scene(
        parse_scene(_slot_scene({"gltf": b.gltf()}, image={"width": 32, "height": 32}))
    )
    img = np.asarray(gl.render(scene).images["final"])
    drawn = img[..., 3] > 0
    assert 1 <= int(drawn.sum()) <= 16
    assert {tuple(c) for c in img[drawn][:, :3].tolist()} == {(255, 0, 0)}


def test_mesh_scene_picks_which_of_the_files_scenes_is_drawn() -> None:
    """glTF 2.0 section 3.5.2: a file may hold several scenes; `scene` names the default one.
    mesh.scene draws another; absent, the file's own."""
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])  # node 0, in scene 0
    b.doc["meshes"].append({"primitives": [{"attributes": {"POSITION": b.accessor(TRI)}}]})
    b.doc["nodes"].append({"mesh": 1, "translation": [5.0, 0.0, 0.0]})
    b.doc["scenes"].append({"nodes": [1]})
    b.doc["scene"] = 1
    doc = b.gltf()

    def xs(mesh: dict[str, Any]) -> list[float]:
        scene = to_render_scene(parse_scene({"mesh": mesh}))
        return sorted({round(float(x), 6) for x in scene.mesh.positions[:, 0]})

    tri_x = sorted({float(x) for x in TRI[:, 0]})
    assert xs({"gltf": doc}) == [x + 5.0 for x in tri_x]  # the file's default, scene 1
    assert xs({"gltf": doc, "scene": 0}) == tri_x
    assert xs({"gltf": doc, "scene": 1}) == [x + 5.0 for x in tri_x]
    with pytest.raises(SceneError) as exc:
        to_render_scene(parse_scene({"mesh": {"gltf": doc, "scene": 2}}))
    assert exc.value.loc == ("mesh", "scene")
    from schemas.parse import SceneInvalid

    with pytest.raises(SceneInvalid) as bad:
        parse_scene({"mesh": {"builtin": "cube", "scene": 0}})
    assert bad.value.errors[0]["loc"] == ["mesh", "scene"]


def test_a_position_accessor_without_data_is_named() -> None:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    doc = b.gltf()
    del doc["accessors"][0]["bufferView"]
    with pytest.raises(MeshError, match="has no data") as exc:
        gltf.from_gltf(doc)
    assert exc.value.loc[-2:] == ("attributes", "POSITION")


def test_an_unhonoured_extension_is_a_warning() -> None:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    b.doc["extensionsUsed"] = ["KHR_materials_sheen"]
    m = gltf.from_gltf(b.gltf())
    assert any("KHR_materials_sheen" in w for w in m.warnings)


# ------------------------------------------------------------------------------------ cameras


def _with_camera(node: dict[str, Any], camera: dict[str, Any]) -> dict[str, Any]:
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    b.doc["cameras"] = [camera]
    b.doc["nodes"].append({"camera": 0, **node})
    b.doc["scenes"][0]["nodes"].append(1)
    return b.gltf()


def test_camera_gltf_uses_the_files_camera_at_its_node() -> None:
    cam = {"type": "perspective", "perspective": {"yfov": 0.5, "znear": 0.1, "zfar": 50.0}}
    # the node turns the camera 90 degrees about +y: it looks along -x from (4, 0, 0)
    g = _with_camera({"translation": [4.0, 0.0, 0.0], "rotation": _quat((0, 1, 0), 90)}, cam)
    scene = to_render_scene(parse_scene({"mesh": {"gltf": g}, "camera": {"gltf": 0}}))
    view = scene.camera.view
    eye_of_origin = view @ np.array([0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(eye_of_origin[:3], [0, 0, -4], atol=1e-9)
    f = 1 / math.tan(0.25)
    assert scene.camera.projection[1, 1] == pytest.approx(f)
    assert not any("camera(s), not used" in w for w in scene.warnings)


def test_an_unused_file_camera_is_a_warning_and_a_missing_one_is_named() -> None:
    cam = {"type": "orthographic", "orthographic": {"xmag": 1, "ymag": 1, "znear": 0, "zfar": 9}}
    g = _with_camera({"translation": [0.0, 0.0, 5.0]}, cam)
    scene = to_render_scene(parse_scene({"mesh": {"gltf": g}}))
    assert any("camera(s), not used" in w for w in scene.warnings)
    with pytest.raises(SceneError) as exc:
        to_render_scene(parse_scene({"mesh": {"gltf": g}, "camera": {"gltf": 1}}))
    assert exc.value.loc == ("camera", "gltf")


def _centre_of(scene: Any) -> np.ndarray:
    lo, hi = scene.mesh.bounds()
    c = scene.camera.projection @ scene.camera.view @ np.array([*((lo + hi) / 2), 1.0])
    return c[:2] / c[3]


def test_lens_fields_alone_keep_automatic_framing() -> None:
    doc = {"mesh": {"builtin": "cube"}, "camera": {"fov_y": 30.0, "azimuth": 30.0}}
    scene = to_render_scene(parse_scene(doc))
    np.testing.assert_allclose(_centre_of(scene), [0, 0], atol=1e-9)
    # the cube's vertices are its bounding box's corners: all inside the frame, one near an edge
    n = scene.mesh.vertex_count
    p = scene.camera.projection @ scene.camera.view @ np.c_[scene.mesh.positions, np.ones(n)].T
    ndc = np.abs(p[:2] / p[3])
    assert ndc.max() <= 1.0 and ndc.max() > 0.9


@pytest.mark.parametrize(
    ("view", "looking"),
    [
        ("front", [0, 0, -1]),
        ("back", [0, 0, 1]),
        ("right", [-1, 0, 0]),
        ("left", [1, 0, 0]),
        ("top", [0, -1, 0]),
        ("bottom", [0, 1, 0]),
    ],
)
def test_the_automatic_camera_looks_from_the_named_side(view: str, looking: list[int]) -> None:
    scene = to_render_scene(parse_scene({"mesh": {"builtin": "cube"}, "camera": {"view": view}}))
    forward = -scene.camera.view[2, :3]  # eye space looks down -z
    np.testing.assert_allclose(forward, looking, atol=1e-9)
    np.testing.assert_allclose(_centre_of(scene), [0, 0], atol=1e-9)


def test_azimuth_and_elevation_place_the_automatic_camera() -> None:
    doc = {"mesh": {"builtin": "cube"}, "camera": {"azimuth": 90.0, "elevation": 45.0}}
    scene = to_render_scene(parse_scene(doc))
    back = scene.camera.view[2, :3]
    np.testing.assert_allclose(back, [math.sqrt(0.5), math.sqrt(0.5), 0.0], atol=1e-9)


def test_direction_fields_with_an_eye_are_refused() -> None:
    from schemas.parse import SceneInvalid

    with pytest.raises(SceneInvalid) as exc:
        parse_scene({"mesh": {"builtin": "cube"}, "camera": {"eye": [0, 0, 4], "view": "top"}})
    assert any(e["loc"][:2] == ["camera", "view"] for e in exc.value.errors)


# ------------------------------------------------------------------------------------- images


def test_webp_textures_decode(tmp_path: Any) -> None:
    from renderer.images import _oiio, decode_image

    oiio = _oiio()
    pixels = np.zeros((4, 6, 4), dtype=np.uint8)
    pixels[..., 0] = np.arange(6) * 40
    pixels[..., 1] = np.arange(4)[:, None] * 60
    pixels[..., 3] = 255
    path = tmp_path / "t.webp"
    out = oiio.ImageOutput.create(str(path))
    spec = oiio.ImageSpec(6, 4, 4, "uint8")
    assert out.open(str(path), spec)
    out.write_image(pixels)
    out.close()
    got = decode_image(path.read_bytes(), ("textures", 0, "png"))
    assert got.shape == (4, 6, 4)
    # OpenImageIO's WebP writer is lossy: close to what was written, and exactly what a direct
    # read of the file gives
    assert np.abs(got.astype(int) - pixels).max() <= 48
    inp = oiio.ImageInput.open(str(path))
    direct = np.asarray(inp.read_image(0, 0, 0, 3, "uint8")).reshape(4, 6, 3)
    inp.close()
    np.testing.assert_array_equal(got[..., :3], direct)


def test_textures_up_to_the_setting_are_accepted() -> None:
    from renderer.images import decode_image, encode_png

    big = encode_png(np.zeros((2048, 2048, 4), dtype=np.uint8))
    assert decode_image(big, ("t",)).shape == (2048, 2048, 4)
    with pytest.raises(SceneError, match="at most 1024x1024"):
        decode_image(big, ("t",), max_size=1024)


# --------------------------------------------------------------------------- through the service


@pytest.fixture(scope="module")
def client() -> Any:
    from fastapi.testclient import TestClient

    from service.http.app import create_app
    from service.settings import Settings

    with TestClient(
        create_app(Settings(max_vertices=200_000, max_triangles=400_000)),
        base_url="http://localhost",
    ) as c:
        yield c


def test_warnings_are_listed_in_json_and_counted_for_png(client: Any) -> None:
    doc = {"mesh": {"gltf": _animated("LINEAR").gltf()}, "image": {"width": 16, "height": 16}}
    r = client.post("/v1/render", json=doc, headers={"Accept": "application/json"})
    assert r.status_code == 200, r.text
    warnings = r.json()["warnings"]
    assert any("animation" in w for w in warnings)
    r = client.post("/v1/render", json=doc)
    assert r.headers["content-type"] == "image/png"
    assert r.headers["toonlit-warnings"] == str(len(warnings))
    r = client.post("/v1/render", json={"mesh": {"builtin": "cube"}})
    assert r.headers["toonlit-warnings"] == "0"


def test_warnings_travel_in_the_zip(client: Any) -> None:
    import io
    import json
    import zipfile

    doc = {"mesh": {"gltf": _animated("LINEAR").gltf()}, "image": {"width": 16, "height": 16}}
    r = client.post("/v1/render", json=doc, headers={"Accept": "application/zip"})
    z = zipfile.ZipFile(io.BytesIO(r.content))
    assert any("animation" in w for w in json.loads(z.read("warnings.json")))


def test_a_multipart_upload_gets_the_scenes_morph_weights_and_animation(client: Any) -> None:
    import json

    b = _morph_model(None, None)
    fixed = {"image": {"width": 8, "height": 8}, "camera": {"eye": [0.0, 0.0, 5.0]}}
    scene = {"mesh": {"morph_weights": {"0": [1.0, 0.0]}}, **fixed}
    files = {
        "scene": (None, json.dumps(scene), "application/json"),
        "mesh": ("m.glb", b.glb(), "model/gltf-binary"),
    }
    r = client.post("/v1/render", files=files, headers={"Accept": "application/json"})
    assert r.status_code == 200, r.text
    with_weights = r.json()["vertices"]["position_eye"]
    files["scene"] = (None, json.dumps(fixed), "application/json")
    r = client.post("/v1/render", files=files, headers={"Accept": "application/json"})
    assert r.json()["vertices"]["position_eye"] != with_weights


def test_a_hostile_compressed_model_is_a_422_naming_the_field(client: Any) -> None:
    pos, nor, idx = _twin_source()
    doc = _meshopt_doc(pos, nor, idx, count=10**8)
    r = client.post("/v1/render", json={"mesh": {"gltf": doc}})
    assert r.status_code == 422
    assert r.json()["errors"][0]["loc"][-1] == "count"
    pos, nor, idx = _twin_source()
    stream = _draco_stream(pos, nor, idx)
    doc = _draco_doc(stream[:40], pos.shape[0], idx.size)
    r = client.post("/v1/render", json={"mesh": {"gltf": doc}})
    assert r.status_code == 422
    assert r.json()["errors"][0]["loc"][-1] == "KHR_draco_mesh_compression"
    assert client.post("/v1/render", json={"mesh": {"builtin": "cube"}}).status_code == 200


def test_without_the_meshopt_package_the_refusal_names_it(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    pos, nor, idx = _twin_source()
    doc = _meshopt_doc(pos, nor, idx)
    monkeypatch.setitem(sys.modules, "meshoptimizer", None)  # import fails as if absent
    with pytest.raises(MeshError, match="needs the meshoptimizer package"):
        gltf.from_gltf(doc)


# ------------------------------------------------------------------ per-material textures, batches


def _png(rgba: list[int], size: int = 2) -> bytes:
    from renderer.images import encode_png

    return encode_png(np.tile(np.array(rgba, dtype=np.uint8), (size, size, 1)))


def _textured_quads(
    alpha: tuple[str, str] = ("OPAQUE", "OPAQUE"),
    double_sided: tuple[bool, bool] = (False, False),
    texel_alpha: int = 255,
) -> Builder:
    """Two quads side by side, each with a material of its own image (red 2x2, blue 4x4)."""
    b = Builder()
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], dtype=np.float32)
    images = []
    a = texel_alpha
    for k, (rgba, size) in enumerate((([255, 0, 0, a], 2), ([0, 0, 255, a], 4))):
        data = _png(rgba, size)
        images.append({"bufferView": b.view(data), "mimeType": "image/png"})
        del k
    b.doc["images"] = images
    b.doc["samplers"] = [{"magFilter": 9728, "wrapS": 33071, "wrapT": 33071}]
    b.doc["textures"] = [{"source": 0, "sampler": 0}, {"source": 1, "sampler": 0}]
    b.doc["materials"] = [
        {
            "pbrMetallicRoughness": {"baseColorTexture": {"index": k}},
            "alphaMode": alpha[k],
            "doubleSided": double_sided[k],
        }
        for k in range(2)
    ]
    idx = b.accessor(SQUARE_IDX)
    b.mesh(
        [
            {
                "attributes": {
                    "POSITION": b.accessor(SQUARE - np.float32([1.2, 0.5, 0])),
                    "TEXCOORD_0": b.accessor(uv),
                },
                "indices": idx,
                "material": 0,
            },
            {
                "attributes": {
                    "POSITION": b.accessor(SQUARE + np.float32([0.2, -0.5, 0])),
                    "TEXCOORD_0": b.accessor(uv),
                },
                "indices": idx,
                "material": 1,
            },
        ]
    )
    return b


# the final colour from the texture, the final alpha from the lit material (pair 0)
TEXTURE_COLOUR_MATERIAL_ALPHA = {
    "texgen": 0,
    "texture": 0,
    "raster": "pair0",
    "color": {"a": "zero", "b": "zero", "c": "zero", "d": "texture"},
    "alpha": {"a": "zero", "b": "zero", "c": "zero", "d": "raster"},
}


def _slot_scene(mesh: dict[str, Any], **extra: Any) -> dict[str, Any]:
    return {
        "mesh": mesh,
        "camera": {"eye": [0, 0, 3], "projection": "orthographic", "ortho_height": 1.2},
        "image": {"width": 64, "height": 32, "background": [0, 255, 0, 255]},
        "texgens": [{"source": "uv0"}],
        "textures": [{"material": "baseColor"}],
        "stages": [{"preset": "replace", "texgen": 0, "texture": 0}],
        **extra,
    }


@pytest.mark.parametrize(
    ("accuracy", "rate"),
    [("hardware", "vertex"), ("fast", "vertex"), ("reference", "vertex"), ("reference", "pixel")],
)
def test_each_primitive_samples_its_own_material_texture(gl: Any, accuracy: str, rate: str) -> None:
    doc = _slot_scene({"gltf": _textured_quads().gltf()}, accuracy=accuracy, lighting_rate=rate)
    frame = gl.render(to_render_scene(parse_scene(doc)))
    img = np.asarray(frame.images["final"])
    assert img[16, 12].tolist() == [255, 0, 0, 255]
    assert img[16, 52].tolist() == [0, 0, 255, 255]
    assert img[2, 32].tolist() == [0, 255, 0, 255]  # between them: the background
    if frame.vertices is not None:
        # texel indices from each primitive's own texture: 2x2 on the left, 4x4 on the right
        texels = frame.vertices.texels[0]
        assert texels[:4].max() == 1 and texels[4:].max() == 3


def test_the_batch_path_follows_the_mesh_image_path_on_the_duck(gl: Any, assets: Any) -> None:
    """The same texture through a material slot and as a mesh image: the per-vertex values are
    identical; the images differ only as glTF sampling (decoded from sRGB before filtering,
    mipmapped) differs from the exact texel fetch of a mesh image, a few levels on average, in
    every tier and at both rates (the CPU reference at the pixel rate samples as glTF says
    too, and agrees with the GPU's pixel rate within a level or two on average)."""
    from service.render import json_bytes, render_document

    base = {
        "mesh": {"file": str(assets / "Duck.glb")},
        "image": {"width": 96, "height": 96},
        "texgens": [{"source": "uv0"}],
        "stages": [{"preset": "modulate", "texgen": 0, "texture": 0, "raster": "pair0"}],
    }
    batched_at: dict[str, Any] = {}
    for accuracy in ("hardware", "reference"):
        for rate in ("vertex", "pixel"):
            docs = [
                {**base, "textures": [t], "accuracy": accuracy, "lighting_rate": rate}
                for t in (
                    {"mesh_image": 0, "filter": "linear", "wrap": "repeat"},  # the file's sampler
                    {"material": "baseColor"},
                )
            ]
            plain, batched = (
                render_document(parse_scene(d, allow_file=True), renderer=gl) for d in docs
            )
            assert batched.scene.batches and not plain.scene.batches
            assert json_bytes(batched.vertices) == json_bytes(plain.vertices)
            a = np.asarray(Image.open(io.BytesIO(batched.images["final"]))).astype(int)
            p = np.asarray(Image.open(io.BytesIO(plain.images["final"]))).astype(int)
            assert (a[..., 3] == p[..., 3]).all()  # the same silhouette
            drawn = p[..., 3] > 0
            mean = np.abs(a[drawn][:, :3] - p[drawn][:, :3]).mean()
            assert 0 < mean <= 6, (accuracy, rate, mean)
            if rate == "pixel":
                batched_at[accuracy] = a
    gpu, cpu = batched_at["hardware"], batched_at["reference"]
    drawn = gpu[..., 3] > 0
    assert np.abs(gpu[drawn][:, :3] - cpu[drawn][:, :3]).mean() <= 2.0


def test_a_primitive_without_the_slots_texture_samples_white(gl: Any) -> None:
    b = _textured_quads()
    del b.doc["materials"][1]["pbrMetallicRoughness"]["baseColorTexture"]
    img = np.asarray(
        gl.render(to_render_scene(parse_scene(_slot_scene({"gltf": b.gltf()})))).images["final"]
    )
    assert img[16, 12].tolist() == [255, 0, 0, 255]
    assert img[16, 52].tolist() == [255, 255, 255, 255]


def test_texture_transform_and_tex_coord_feed_the_material_uvs() -> None:
    b = _textured_quads()
    uv1 = np.array([[0.5, 0.5]] * 4, dtype=np.float32)
    b.doc["meshes"][0]["primitives"][1]["attributes"]["TEXCOORD_1"] = b.accessor(uv1)
    b.doc["materials"][1]["pbrMetallicRoughness"]["baseColorTexture"] = {
        "index": 1,
        "texCoord": 1,
        "extensions": {
            "KHR_texture_transform": {
                "offset": [0.25, 0.0],
                "scale": [2.0, 2.0],
                "rotation": math.pi / 2,
            }
        },
    }
    scene = to_render_scene(parse_scene(_slot_scene({"gltf": b.gltf()})))
    uv = scene.mesh.uv0
    assert uv is not None
    np.testing.assert_allclose(uv[:4], [[0, 1], [1, 1], [1, 0], [0, 0]])
    # T R S (0.5, 0.5): scale -> (1, 1); rotate by 90 degrees as viewers do, counter-clockwise
    # with v down: u' = cos u + sin v = 1, v' = -sin u + cos v = -1 (not the extension's GLSL
    # listing, an erratum); then offset (0.25, 0) -> (1.25, -1)
    np.testing.assert_allclose(uv[4:], [[1.25, -1.0]] * 4, atol=1e-12)


def _wrapped_quad(wrap_t: int) -> dict[str, Any]:
    """A quad over [-1, 1]^2 with uv = (x + 1, y + 1), textured by a 2x2 image (row 0 red,
    green; row 1 blue, white) through a sampler repeating s and wrapping t by `wrap_t`."""
    from renderer.images import encode_png

    b = Builder()
    texels = np.array([[[255, 0, 0, 255], [0, 255, 0, 255]], [[0, 0, 255, 255], [255] * 4]])
    png = encode_png(texels.astype(np.uint8))
    b.doc["images"] = [{"bufferView": b.view(png), "mimeType": "image/png"}]
    b.doc["samplers"] = [{"magFilter": 9728, "wrapS": 10497, "wrapT": wrap_t}]
    b.doc["textures"] = [{"source": 0, "sampler": 0}]
    b.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    quad = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float32)
    uv = (quad[:, :2] + 1).astype(np.float32)
    b.mesh(
        [
            {
                "attributes": {"POSITION": b.accessor(quad), "TEXCOORD_0": b.accessor(uv)},
                "indices": b.accessor(np.array([0, 1, 2, 0, 2, 3], dtype=np.uint32)),
                "material": 0,
            }
        ]
    )
    return _slot_scene(
        {"gltf": b.gltf()},
        camera={"eye": [0, 0, 3], "projection": "orthographic", "ortho_height": 2.0},
        image={"width": 64, "height": 64},
    )


def test_a_samplers_wrap_t_applies_to_t(gl: Any) -> None:
    """wrapT CLAMP_TO_EDGE beside wrapS REPEAT (glTF 2.0 section 3.8.4). A material texture is
    sampled as glTF says (GL's nearest, i = floor(2v)): where v is in (1.05, 1.45) that is row
    2, clamped to row 1 (blue, white), repeated to row 0 (red, green); s repeats either way, so
    both columns show."""
    rows = {"clamp": {(0, 0, 255), (255, 255, 255)}, "repeat": {(255, 0, 0), (0, 255, 0)}}
    for code, name in ((33071, "clamp"), (10497, "repeat")):
        scene = to_render_scene(parse_scene(_wrapped_quad(code)))
        assert scene.batches[0].textures[0].wraps == ("repeat", name)
        img = np.asarray(gl.render(scene).images["final"])
        # image row r shows y = 1 - (r + 0.5) / 32, so v = 2 - (r + 0.5) / 32
        band = img[18:30, 2:62, :3].reshape(-1, 3)
        assert {tuple(c) for c in band.tolist()} == rows[name], name
        # the CPU reference agrees
        ref = to_render_scene(parse_scene({**_wrapped_quad(code), "accuracy": "reference"}))
        assert np.array_equal(np.asarray(gl.render(ref).images["final"]), img), name


def test_cull_material_follows_double_sided(gl: Any) -> None:
    b = _textured_quads(double_sided=(True, False))
    doc = _slot_scene({"gltf": b.gltf()}, image={"width": 64, "height": 32, "cull": "material"})
    doc["camera"] = {"eye": [0, 0, -3], "projection": "orthographic", "ortho_height": 1.2}
    img = np.asarray(gl.render(to_render_scene(parse_scene(doc))).images["final"])
    # seen from behind (x is mirrored): the double-sided red quad stays, the blue one is culled
    assert img[16, 52].tolist() == [255, 0, 0, 255]
    assert img[16, 12].tolist() == [0, 0, 0, 0]


def test_an_opaque_material_ignores_its_texture_alpha() -> None:
    b = _textured_quads(alpha=("OPAQUE", "BLEND"), texel_alpha=128)
    scene = to_render_scene(parse_scene(_slot_scene({"gltf": b.gltf()})))
    opaque, blend = scene.batches
    assert (opaque.textures[0].texels[..., 3] == 255).all()
    assert (blend.textures[0].texels[..., 3] == 128).all()


def test_alpha_mask_discards_below_the_cutoff(gl: Any) -> None:
    b = _textured_quads(alpha=("MASK", "MASK"))
    b.doc["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = [1, 1, 1, 0.3]
    b.doc["materials"][1]["pbrMetallicRoughness"]["baseColorFactor"] = [1, 1, 1, 0.7]
    doc = _slot_scene(
        {"gltf": b.gltf()},
        channels={"alpha0": {"material_source": "gltf"}},
        stages=[TEXTURE_COLOUR_MATERIAL_ALPHA],
    )
    for accuracy in ("hardware", "reference"):
        img = np.asarray(
            gl.render(to_render_scene(parse_scene({**doc, "accuracy": accuracy}))).images["final"]
        )
        assert img[16, 12].tolist() == [0, 255, 0, 255]  # 0.3 < 0.5: the background shows
        assert img[16, 52].tolist() == [0, 0, 255, byte(0.7)]


def test_alpha_blend_is_drawn_last_and_blended(gl: Any) -> None:
    b = _textured_quads(alpha=("BLEND", "OPAQUE"))
    b.doc["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = [1, 1, 1, 0.5]
    g = b.gltf()
    doc = _slot_scene(
        {"gltf": g},
        channels={"alpha0": {"material_source": "gltf"}},
        stages=[TEXTURE_COLOUR_MATERIAL_ALPHA],
    )
    scene = to_render_scene(parse_scene(doc))
    assert [bt.alpha for bt in scene.batches] == ["blend", "opaque"]
    from renderer.scene import draw_order

    assert [bt.alpha for bt in draw_order(scene)] == ["opaque", "blend"]
    img = np.asarray(gl.render(scene).images["final"])
    # over the green background: red at alpha 128/255 blended
    a = 128 / 255
    want = [round(255 * a), round(255 * (1 - a)), 0]
    assert np.abs(img[16, 12][:3].astype(int) - want).max() <= 1


def test_draco_present_but_not_required_is_decoded_not_drawn_as_zeros() -> None:
    pos, nor, idx = _twin_source()
    stream = _draco_stream(pos, nor, idx)
    doc = _draco_doc(stream, pos.shape[0], idx.size, required=False)
    ext = doc["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]
    ext["attributes"] = _draco_ids(stream)
    m = gltf.from_gltf(doc)
    np.testing.assert_array_equal(m.positions, pos.astype(np.float64))


def test_the_command_line_prints_warnings_and_batch_records_keep_them(tmp_path: Any) -> None:
    import json

    from service.batch import discover, render_task

    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "model.glb").write_bytes(_animated("LINEAR").glb())
    scene = {"mesh": {"file": "model.glb"}, "image": {"width": 16, "height": 16}}
    path = tmp_path / "scenes" / "animated.json"
    path.write_text(json.dumps(scene))
    r = toonlit("render", str(path), "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    assert "toonlit: warning: the model has 1 animation(s)" in r.stderr
    (task,) = discover(tmp_path / "scenes")
    record = render_task(task, str(tmp_path / "batch"))
    assert record["status"] == "done"
    assert any("animation" in w for w in record["warnings"])


# ------------------------------------------------------------------------------- placement


# the two triangles' normals of the quad below, in the file's space
OBJECT_FACES = np.array([[0.0, 0.0, 1.0], [-0.5, -0.5, 1.0]])


def test_a_large_mixed_tree_is_placed_as_the_spec_composes_it_node_by_node() -> None:
    """Placement is done in arrays (a tree level at a time, one stacked product per mesh
    primitive); this composes every node's world matrix one at a time from the spec's TRS and
    column-major matrices, and checks every vertex, normal and winding, in traversal order."""
    rng = np.random.default_rng(26)
    b = Builder()
    quad = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.5]], np.float32)
    p, i = b.accessor(quad), b.accessor(np.array([0, 1, 2, 1, 3, 2], np.uint16))
    nrm = b.accessor(np.tile(np.array([[0, 0, 1]], np.float32), (4, 1)))
    b.doc["meshes"] = [
        {"primitives": [{"attributes": {"POSITION": p, "NORMAL": nrm}, "indices": i}]},
        {"primitives": [{"attributes": {"POSITION": p}, "indices": i}] * 2},  # smooth normals
    ]
    nodes: list[dict[str, Any]] = []
    local = []
    for k in range(600):
        node: dict[str, Any] = {"mesh": int(k % 3 == 0)} if k % 4 else {}
        kind = k % 5
        m = np.eye(4)
        if kind == 1:
            node["translation"] = rng.normal(size=3).tolist()
            m[:3, 3] = node["translation"]
        elif kind == 2:
            q = rng.normal(size=4)
            q /= np.linalg.norm(q)
            s = rng.choice([-1.0, 1.0], 3) * rng.uniform(0.5, 2, 3)  # some mirror
            node |= {"rotation": q.tolist(), "scale": s.tolist(), "translation": [1.0, -2.0, 0.5]}
            m[:3, :3] = spec_rotation(q) @ np.diag(s)
            m[:3, 3] = node["translation"]
        elif kind == 3:
            m[:3, :3] = rng.normal(size=(3, 3))
            m[:3, 3] = rng.normal(size=3)
            node["matrix"] = m.T.ravel().tolist()  # column-major
        nodes.append(node)
        local.append(m)
    parent: dict[int, int] = {}
    roots = []
    for k in range(600):
        if k % 7 == 0:
            roots.append(k)
        else:
            up = int(rng.integers(max(0, k - 9), k))  # a forest about 60 levels deep
            nodes[up].setdefault("children", []).append(k)
            parent[k] = up
    b.doc["nodes"], b.doc["scenes"] = nodes, [{"nodes": roots}]
    mesh = gltf.from_gltf(b.gltf())

    def world(k: int) -> Any:
        return local[k] if k not in parent else world(parent[k]) @ local[k]

    visit: list[int] = []
    stack = list(reversed(roots))
    while stack:
        k = stack.pop()
        visit.append(k)
        stack.extend(reversed(nodes[k].get("children", [])))
    placed = []
    for k in visit:
        if "mesh" in nodes[k]:
            placed += [k] * len(b.doc["meshes"][nodes[k]["mesh"]]["primitives"])
    assert len(mesh.primitives) == len(placed) > 300
    for prim, k in zip(mesh.primitives, placed, strict=True):
        w = world(k)
        at = slice(prim.first_vertex, prim.first_vertex + prim.vertex_count)
        np.testing.assert_allclose(mesh.positions[at], quad @ w[:3, :3].T + w[:3, 3], atol=1e-9)
        tris = mesh.indices[prim.first_triangle : prim.first_triangle + prim.triangle_count]
        corners = mesh.positions[tris.astype(np.int64) + 0]
        facing = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        # front faces stay front, mirrored or not: cross(La, Lb) = det(L) L^-T cross(a, b),
        # so the placed winding must face along L^-T of the file's face normal
        inv_t = np.linalg.inv(w[:3, :3]).T
        assert (np.einsum("ij,ij->i", facing, OBJECT_FACES @ inv_t.T) > 0).all()
        if nodes[k]["mesh"] == 0:
            n = inv_t @ [0.0, 0.0, 1.0]
            want = np.tile(n / np.linalg.norm(n), (4, 1))
        else:  # computed: the area-weighted face normals summed where faces meet
            sums = np.zeros((4, 3))
            for tri, f in zip(tris.astype(np.int64) - prim.first_vertex, facing, strict=True):
                sums[tri] += f
            want = sums / np.linalg.norm(sums, axis=1, keepdims=True)
        np.testing.assert_allclose(mesh.normals[at], want, atol=1e-9)


@pytest.mark.parametrize(
    ("accuracy", "rate"), [("hardware", "vertex"), ("hardware", "pixel"), ("reference", "pixel")]
)
def test_a_far_checkerboard_averages_through_its_mipmaps_in_every_path(
    gl: Any, accuracy: str, rate: str
) -> None:
    """glTF sampling minifies through mipmaps made in linear light: a black and white
    checkerboard repeated 30 times over 32 pixels averages to the encoding of linear 0.5 (188),
    where level 0 alone aliases into black and white. The GPU does it in its sampler, the CPU
    reference at the pixel rate from the rasterised uv derivatives."""
    from renderer.images import encode_png

    b = Builder()
    board = np.zeros((8, 8, 4), dtype=np.uint8)
    board[..., 3] = 255
    board[(np.add.outer(np.arange(8), np.arange(8)) % 2) == 0, :3] = 255
    b.doc["images"] = [{"bufferView": b.view(encode_png(board)), "mimeType": "image/png"}]
    b.doc["samplers"] = [{"magFilter": 9728, "wrapS": 10497, "wrapT": 10497}]  # minFilter: default
    b.doc["textures"] = [{"source": 0, "sampler": 0}]
    b.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    quad = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float32)
    uv = np.array([[0, 30], [30, 30], [30, 0], [0, 0]], dtype=np.float32)
    b.mesh([{"attributes": {"POSITION": b.accessor(quad), "TEXCOORD_0": b.accessor(uv)},
             "indices": b.accessor(np.array([0, 1, 2, 0, 2, 3], dtype=np.uint16)), "material": 0}])  # fmt: skip
    doc = _slot_scene(
        {"gltf": b.gltf()},
        camera={"eye": [0, 0, 3], "projection": "orthographic", "ortho_height": 2.0},
        image={"width": 32, "height": 32},
        accuracy=accuracy,
        lighting_rate=rate,
    )
    img = np.asarray(gl.render(to_render_scene(parse_scene(doc))).images["final"]).astype(float)
    inner = img[4:-4, 4:-4, :3]
    assert abs(inner.mean() - byte(srgb(0.5))) <= 6, inner.mean()
    assert inner.std() <= 8, inner.std()
