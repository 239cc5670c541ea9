"""Clips by name and sheet tags named for a game (issue 35): `animation.name` picks a clip, a
name the model lacks is a 422 that lists its clips, and the sheet's tags are `<clip>_<direction>`
with the direction the character faces on screen."""

from __future__ import annotations

import base64
import io
import json
import zipfile
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.bench.frames import walker_glb
from service.frames.formats import direction_names
from service.http.app import create_app
from service.settings import Settings


@pytest.fixture(scope="module")
def client() -> Any:
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        yield c


def _doc(glb: bytes, **extra: Any) -> dict[str, Any]:
    return {
        "mesh": {"glb": base64.b64encode(glb).decode()},
        "image": {"width": 32, "height": 32, "background": [0, 0, 0, 0]},
        **extra,
    }


def test_a_clip_by_name_renders_as_by_its_index(client: Any, assets: Path) -> None:
    robot = (assets / "RobotExpressive.glb").read_bytes()
    by_name = client.post(
        "/v1/render", json=_doc(robot, animation={"name": "Walking", "time": 0.3})
    )
    by_index = client.post("/v1/render", json=_doc(robot, animation={"index": 10, "time": 0.3}))
    assert by_name.status_code == by_index.status_code == 200, by_name.text[:300]
    assert by_name.content == by_index.content
    other = client.post("/v1/render", json=_doc(robot, animation={"name": "Running", "time": 0.3}))
    assert other.status_code == 200 and other.content != by_name.content


def test_a_missing_clip_name_lists_the_models_clips(client: Any, assets: Path) -> None:
    robot = (assets / "RobotExpressive.glb").read_bytes()
    r = client.post("/v1/render", json=_doc(robot, animation={"name": "Moonwalk"}))
    assert r.status_code == 422 and r.headers["content-type"] == "application/problem+json"
    problem = r.json()
    assert problem["errors"][0]["loc"] == ["animation", "name"]
    assert "'Walking'" in problem["detail"] and "'Dance'" in problem["detail"]
    both = client.post("/v1/render", json=_doc(robot, animation={"name": "Walking", "index": 1}))
    assert both.status_code == 422 and "not both" in both.text


def test_sheet_tags_name_the_clip_and_where_the_character_faces(client: Any, assets: Path) -> None:
    robot = (assets / "RobotExpressive.glb").read_bytes()
    doc = _doc(robot, animation={"name": "Walking", "frames": 2}, turntable={"frames": 8})
    r = client.post("/v1/render", json=doc, headers={"Accept": "application/zip"})
    assert r.status_code == 200, r.text[:300]
    tags = json.loads(zipfile.ZipFile(io.BytesIO(r.content)).read("sheet.json"))["meta"][
        "frameTags"
    ]
    # the turntable from azimuth 0 (the camera on the model's front, +Z) round towards +X
    assert [t["name"] for t in tags] == [
        f"Walking_{d}" for d in ("S", "SW", "W", "NW", "N", "NE", "E", "SE")
    ]
    # the unnamed clip of the walker is clip0, as animation.name may name it too
    walker = walker_glb()
    named = client.post("/v1/render", json=_doc(walker, animation={"name": "clip0", "time": 0.2}))
    indexed = client.post("/v1/render", json=_doc(walker, animation={"time": 0.2}))
    assert named.status_code == 200 and named.content == indexed.content


def test_direction_names_by_count() -> None:
    assert direction_names([0, 90, 180, 270]) == ["S", "W", "N", "E"]
    assert direction_names([0, 180]) == ["S", "N"]
    assert direction_names([22.5 * k for k in range(16)])[:4] == ["S", "SSW", "SW", "WSW"]
    assert direction_names([0, 10]) == ["S0", "S1"]  # two that round to one name stay apart


def _root_under_a_rotated_parent() -> bytes:
    """A triangle on a root joint under a parent turned -90 degrees about x (Blender's Z-up
    armature as glTF's Y-up): the clip moves the root along its local +y (the world's -z, a
    walk's drift) by 2 and its local +z (the world's +y, a bob) by 0.5."""
    import numpy as np

    from tests.gltf_builder import TRI, Builder

    b = Builder()
    pos = b.accessor(TRI)
    root = b.mesh([{"attributes": {"POSITION": pos}}])
    b.doc["scenes"][0]["nodes"] = [len(b.doc["nodes"])]
    b.doc["nodes"].append({"rotation": [-0.7071068, 0, 0, 0.7071068], "children": [root]})
    t = b.accessor(np.array([0.0, 1.0], np.float32), min=[0.0], max=[1.0])
    moves = b.accessor(np.array([[0, 0, 0], [0, 2, 0.5]], np.float32))
    b.doc["animations"] = [
        {
            "channels": [{"sampler": 0, "target": {"node": root, "path": "translation"}}],
            "samplers": [{"input": t, "output": moves}],
        }
    ]
    return b.glb()


def test_in_place_holds_the_world_horizontal_position_of_a_root_under_a_rotated_parent() -> None:
    import numpy as np

    from renderer.gltf import open_gltf, parse_glb
    from renderer.gltf.scene import GltfOptions, poses

    doc, binary = parse_glb(_root_under_a_rotated_parent())

    def centres(in_place: bool) -> list[np.ndarray]:
        g = open_gltf(doc, binary, source="mesh")
        options = GltfOptions(animation=(0, 0.0), hold_root_at=0.0 if in_place else None)
        meshes, _ = poses(g, None, options, times=[0.0, 0.5, 1.0])
        return [m.positions.mean(axis=0) for m in meshes]

    free, held = centres(False), centres(True)
    # without in_place: the walk drifts along the world's -z and bobs up the world's y
    assert free[2][2] == pytest.approx(free[0][2] - 2.0, abs=1e-5)
    assert free[2][1] == pytest.approx(free[0][1] + 0.5, abs=1e-5)
    # in place: no world horizontal drift at any time, and the world height kept as animated
    for c, f in zip(held, free, strict=True):
        assert c[0] == pytest.approx(held[0][0], abs=1e-6)
        assert c[2] == pytest.approx(held[0][2], abs=1e-6)
        assert c[1] == pytest.approx(f[1], abs=1e-6)


def _opaque_colours(png: bytes) -> set[tuple[int, int, int]]:
    import numpy as np

    from renderer.images import decode_image

    img = decode_image(png, ("sheet",))
    return {tuple(int(v) for v in c) for c in np.unique(img[img[:, :, 3] > 0][:, :3], axis=0)}


def test_a_counted_palette_holds_over_the_whole_sheet(client: Any) -> None:
    doc = _doc(
        walker_glb(),
        turntable={"frames": 8},
        animation={"frames": 4},
        pixel_art={"downscale": 2, "palette": 6},
        look={"kind": "cel"},
    )
    r = client.post("/v1/render", json=doc, headers={"Accept": "application/zip"})
    assert r.status_code == 200, r.text[:300]
    z = zipfile.ZipFile(io.BytesIO(r.content))
    sheet = _opaque_colours(z.read("sprite_sheet.png"))
    assert 2 <= len(sheet) <= 6, len(sheet)  # at most 6 over all 32 frames, not 6 a frame
    frames = [n for n in z.namelist() if n.startswith("frames/") and n.endswith("final.png")]
    assert all(_opaque_colours(z.read(n)) <= sheet for n in frames)
    # one frame alone keeps the palette it always had (its own median cut)
    one = _doc(walker_glb(), pixel_art={"downscale": 2, "palette": 6}, look={"kind": "cel"})
    assert len(_opaque_colours(client.post("/v1/render", json=one).content)) <= 6


def test_a_fixed_palette_takes_the_nearest_colour_in_oklab(client: Any) -> None:
    import numpy as np

    from renderer.finish import nearest_palette

    palette = [[200, 40, 40], [40, 40, 200], [240, 240, 240]]
    doc = _doc(walker_glb(), pixel_art={"palette": palette}, look={"kind": "cel"})
    r = client.post("/v1/render", json=doc)
    assert r.status_code == 200, r.text[:300]
    assert _opaque_colours(r.content) <= {tuple(c) for c in palette}
    img = np.zeros((1, 3, 4), np.uint8)
    img[0, :, 3] = 255
    img[0, 0, :3] = (180, 70, 60)  # reddish
    img[0, 1, :3] = (70, 80, 170)  # bluish
    img[0, 2, :3] = (210, 210, 200)  # light
    out = nearest_palette(img, tuple(tuple(c) for c in palette))  # type: ignore[misc]
    assert [tuple(int(v) for v in p[:3]) for p in out[0]] == [tuple(c) for c in palette]
    bad = client.post("/v1/render", json=_doc(walker_glb(), pixel_art={"palette": [[300, 0, 0]]}))
    assert bad.status_code == 422 and bad.json()["errors"][0]["loc"][:2] == ["pixel_art", "palette"]


# ------------------------------------------------------------- .gltf with its files over HTTP


def _separate(glb: bytes) -> tuple[bytes, dict[str, bytes]]:
    """A .glb as Blender's "glTF Separate" writes it: the JSON, a .bin, each image a file."""
    from renderer.gltf import parse_glb

    doc, binary = parse_glb(glb)
    assert binary is not None
    files: dict[str, bytes] = {}
    for i, image in enumerate(doc.get("images", [])):
        view = doc["bufferViews"][image.pop("bufferView")]
        start = view.get("byteOffset", 0)
        name = f"textures/image {i}.png"  # a folder and a space: URIs are percent-encoded
        files[name] = binary[start : start + view["byteLength"]]
        image["uri"] = f"textures/image%20{i}.png"
        image.pop("mimeType", None)
    doc["buffers"] = [{"byteLength": len(binary), "uri": "model.bin"}]
    files["model.bin"] = binary
    return json.dumps(doc).encode(), files


def test_a_gltf_with_its_files_renders_as_its_glb(client: Any, assets: Path) -> None:
    duck = (assets / "Duck.glb").read_bytes()
    scene = json.dumps({"image": {"width": 48, "height": 48}, "look": {"kind": "cel"}})
    glb = client.post(
        "/v1/render",
        files={"scene": (None, scene, "application/json"),
               "mesh": ("duck.glb", duck, "model/gltf-binary")},
    )  # fmt: skip
    assert glb.status_code == 200, glb.text[:300]
    text, files = _separate(duck)
    parts: list[tuple[str, tuple[str | None, bytes | str, str]]] = [
        ("scene", (None, scene, "application/json")),
        ("mesh", ("duck.gltf", text, "model/gltf+json")),
    ]
    parts += [("file", (name, data, "application/octet-stream")) for name, data in files.items()]
    separate = client.post("/v1/render", files=parts)
    assert separate.status_code == 200, separate.text[:300]
    assert separate.content == glb.content
    # one zip of the folder, too, and POST /v1/models takes either
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("duck/duck.gltf", text)
        for name, data in files.items():
            z.writestr(f"duck/{name}", data)
    zipped = client.post(
        "/v1/render",
        files={"scene": (None, scene, "application/json"),
               "mesh": ("duck.zip", buf.getvalue(), "application/zip")},
    )  # fmt: skip
    assert zipped.status_code == 200 and zipped.content == glb.content
    stored = client.post("/v1/models", files=parts[1:])
    assert stored.status_code == 201, stored.text[:300]
    # a file it names that was not sent: a 422 naming the URI's field
    missing = client.post("/v1/render", files=parts[:2])
    assert missing.status_code == 422
    assert missing.json()["errors"][0]["loc"] == ["mesh", "buffers", 0, "uri"]
    assert "model.bin" in missing.json()["detail"]
    # a path is never opened: a URI naming /etc/passwd is just a part nobody sent
    doc = json.loads(text)
    doc["buffers"][0]["uri"] = "/etc/passwd"
    escaped = client.post(
        "/v1/render",
        files=[parts[0], ("mesh", ("x.gltf", json.dumps(doc), "model/gltf+json"))],
    )
    assert escaped.status_code == 422 and "did not send" in escaped.json()["detail"]


def test_an_anti_aliased_silhouette_ring_leaves_no_background_inside(client: Any) -> None:
    """With samples 4 the figure's edge is partly transparent; the ring is laid under it, so no
    partly transparent pixel is left between body and ink (14,000 were, on a sheet)."""
    import numpy as np

    from renderer.images import decode_image

    doc = {
        "mesh": {"builtin": "sphere", "detail": 3},
        "image": {"width": 96, "height": 96, "background": [0, 0, 0, 0], "samples": 4},
        "outline": {"method": "silhouette", "width": 2, "color": [20, 10, 30, 255]},
        "look": {"kind": "cel"},
    }
    img = decode_image(client.post("/v1/render", json=doc).content, ("final",))
    alpha = img[:, :, 3]
    assert not ((alpha > 0) & (alpha < 255)).any()
    ink = (img[:, :, :3] == (20, 10, 30)).all(axis=2) & (alpha == 255)
    assert ink.sum() > 100
    # the edge blended into the ink: pixels neither body nor ink lie between them, opaque
    plain = {**doc, "image": {**doc["image"], "samples": 1}}
    aliased = decode_image(client.post("/v1/render", json=plain).content, ("final",))
    assert set(np.unique(aliased[:, :, 3])) <= {0, 255}  # without AA nothing changes


def test_eight_directions_by_twelve_frames_fit_one_request(client: Any) -> None:
    """96 frames (the 64-frame limit refused 8 directions x 12 frames); TOONLIT_MAX_FRAMES
    bounds them, with a 413 that names the field and the setting."""
    doc = _doc(walker_glb(), turntable={"frames": 8}, animation={"frames": 12})
    doc["image"] = {"width": 16, "height": 16, "background": [0, 0, 0, 0]}
    r = client.post("/v1/render", json=doc, headers={"Accept": "application/zip"})
    assert r.status_code == 200, r.text[:300]
    sheet = json.loads(zipfile.ZipFile(io.BytesIO(r.content)).read("sheet.json"))
    assert len(sheet["frames"]) == 96 and len(sheet["meta"]["frameTags"]) == 8
    with TestClient(create_app(Settings(max_frames=64)), base_url="http://localhost") as small:
        refused = small.post("/v1/render", json=doc)
    assert refused.status_code == 413, refused.text[:300]
    assert refused.json()["errors"][0]["loc"] == ["animation"]
    assert "TOONLIT_MAX_FRAMES" in refused.json()["detail"]


@pytest.mark.gl
def test_a_textured_sheet_uploads_its_texture_once(assets: Path) -> None:
    """The Milk Truck's 2048 px texture, turned 4 times: uploaded (and mipmapped) for the
    sheet as often as for one frame, not once a frame, and each frame the bytes it has drawn
    alone."""
    import numpy as np

    from renderer.gl import GLRenderer
    from schemas.boundary import request_scenes
    from schemas.parse import parse_scene
    from service.render import render_frames

    truck = (assets / "CesiumMilkTruck.glb").read_bytes()
    doc = parse_scene(_doc(truck, turntable={"frames": 4}, look={"kind": "cel"}))
    gl = GLRenderer()
    try:
        sizes: list[tuple[int, int]] = []
        texture = gl.ctx.texture

        def counted(size: Any, *args: Any, **kwargs: Any) -> Any:
            sizes.append(tuple(size))
            return texture(size, *args, **kwargs)

        gl.ctx.texture = counted  # type: ignore[method-assign]
        _, frames = render_frames(doc, renderer=gl)
        sheet = len([s for s in sizes if max(s) >= 1024])
        sizes.clear()
        alone = [gl.render(s) for s in request_scenes(doc)]
        apart = len([s for s in sizes if max(s) >= 1024])
        # the look reads the image twice (its material colour, decoded from sRGB, and a
        # stage's texel): uploaded that often for the whole sheet, where apart each frame did
        assert 1 <= sheet <= 2 and apart == 4 * sheet, (sheet, apart)
        for a, b in zip(frames, alone, strict=True):
            np.testing.assert_array_equal(a.images["final"], b.images["final"])
    finally:
        gl.release()


# ------------------------------------------------------------------------ the ground pivot


def _sheet(client: Any, doc: dict[str, Any]) -> tuple[dict[str, Any], zipfile.ZipFile]:
    r = client.post("/v1/render", json=doc, headers={"Accept": "application/zip"})
    assert r.status_code == 200, r.text[:300]
    z = zipfile.ZipFile(io.BytesIO(r.content))
    return json.loads(z.read("sheet.json")), z


@pytest.mark.parametrize("model", ["RobotExpressive.glb", "rotated parent"])
def test_the_ground_pivot_is_one_pixel_in_every_direction_and_time(
    client: Any, assets: Path, model: str
) -> None:
    glb = (
        (assets / model).read_bytes() if model.endswith(".glb") else _root_under_a_rotated_parent()
    )
    animation: dict[str, Any] = {"frames": 4, "in_place": True}
    if model == "RobotExpressive.glb":
        animation["name"] = "Walking"
    doc = _doc(glb, animation=animation, turntable={"frames": 8})
    doc["image"] = {"width": 96, "height": 96, "background": [0, 0, 0, 0]}
    sheet, _ = _sheet(client, doc)  # no sheet.pivot: ground, the default with times
    pivots = {(f["pivot"]["x"] * 96, f["pivot"]["y"] * 96) for f in sheet["frames"]}
    xs, ys = [p[0] for p in pivots], [p[1] for p in pivots]
    assert max(xs) - min(xs) <= 0.5 and max(ys) - min(ys) <= 0.5, pivots
    pixi = json.loads(_sheet(client, doc)[1].read("sheet.pixi.json"))
    anchors = {(f["anchor"]["x"], f["anchor"]["y"]) for f in pixi["frames"].values()}
    assert anchors == {(f["pivot"]["x"], f["pivot"]["y"]) for f in sheet["frames"]}


def test_a_standing_characters_feet_land_on_the_ground_pivot(client: Any, assets: Path) -> None:
    """Seen level (elevation 0) through an orthographic lens, the ground is a line: the lowest
    opaque pixel of every direction of the robot standing is the pivot's row, within 1 px.
    (Through the default perspective lens a foot's near edge falls below the point under the
    root: 1.6 px at 128 px, seen level.)"""
    import numpy as np

    from renderer.images import decode_image

    robot = (assets / "RobotExpressive.glb").read_bytes()
    doc = _doc(
        robot, animation={"name": "Idle", "frames": 2}, turntable={"frames": 4, "elevation": 0}
    )
    doc["image"] = {"width": 128, "height": 128, "background": [0, 0, 0, 0]}
    doc["camera"] = {"projection": "orthographic"}
    sheet, z = _sheet(client, doc)
    for i, f in enumerate(sheet["frames"]):
        img = decode_image(z.read(f"frames/{i:03d}/final.png"), ("f",))
        rows = np.flatnonzero(img[:, :, 3].any(axis=1))
        feet = rows[-1] + 1  # the bottom edge of the lowest opaque pixel
        assert abs(feet - f["pivot"]["y"] * 128) <= 1.0, (i, feet, f["pivot"])


def test_model_forward_names_the_front_s(client: Any, assets: Path) -> None:
    """A model made facing +x says so (model.forward), and the camera on +x is then S."""
    robot = (assets / "RobotExpressive.glb").read_bytes()
    doc = _doc(robot, animation={"name": "Idle", "frames": 1}, turntable={"frames": 8})
    tags = [
        t["name"]
        for t in _sheet(client, {**doc, "model": {"forward": "+x"}})[0]["meta"]["frameTags"]
    ]
    # the turntable from azimuth 0 towards +x: its third direction (azimuth 90) is on +x
    assert tags == [f"Idle_{d}" for d in ("E", "SE", "S", "SW", "W", "NW", "N", "NE")]
    as_angle = _sheet(client, {**doc, "model": {"forward": 90.0}})[0]["meta"]["frameTags"]
    assert [t["name"] for t in as_angle] == tags
    bad = client.post("/v1/render", json={**doc, "model": {"forward": "up"}})
    assert bad.status_code == 422 and bad.json()["errors"][0]["loc"][:2] == ["model", "forward"]
