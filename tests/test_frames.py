"""Several frames in one request (views, turntable): each frame is the render of its camera,
the sprite sheet's cells are the frames, and the whole request compiles one program."""

from __future__ import annotations

import base64
import io
import json
import math
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from renderer.images import decode_image
from service.http.app import create_app
from service.settings import Settings
from tests.helpers import toonlit

BASE: dict[str, Any] = {
    "mesh": {"builtin": "knot", "detail": 2},
    "texgens": [{"source": "color0"}],
    "textures": [{"rows": [[[40, 30, 80, 255], [200, 90, 120, 255], [255, 230, 190, 255]]]}],
    "stages": [{"preset": "replace"}],
    "image": {"width": 40, "height": 32},
}
VIEWS = [{"eye": [0, 0, 3]}, {"eye": [3, 0.5, 0]}, {"eye": [0, 3, 0.01]}]


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    with TestClient(
        create_app(Settings(max_dump_values=200_000)), base_url="http://localhost"
    ) as c:
        yield c


def _png(data: bytes) -> np.ndarray:
    return decode_image(data, ("x",))


def test_each_view_is_the_render_of_its_camera_byte_for_byte(client: TestClient) -> None:
    r = client.post(
        "/v1/render", json={**BASE, "views": VIEWS}, headers={"Accept": "application/zip"}
    )
    assert r.status_code == 200, r.text
    z = zipfile.ZipFile(io.BytesIO(r.content))
    # a sheet's default light turns with each view: the single render's is the same light in
    # view space (the default light of one frame stays in the world)
    view_light = [{"kind": "directional", "direction": [-1, -1, -1], "space": "view"}]
    world = client.post("/v1/render", json={**BASE, "camera": VIEWS[1]}).content
    for i, cam in enumerate(VIEWS):
        single = client.post("/v1/render", json={**BASE, "camera": cam, "lights": view_light})
        assert z.read(f"frames/{i:03d}/final.png") == single.content, i
    assert z.read("frames/001/final.png") != world  # lit from elsewhere in the world
    meta = json.loads(z.read("frames.json"))
    assert meta["grid"] == {
        "columns": 2,
        "rows": 2,
        "cell_width": 40,
        "cell_height": 32,
        "frames": 3,
    }


def test_the_sprite_sheet_cells_are_the_frames(client: TestClient) -> None:
    doc = {**BASE, "turntable": {"frames": 5, "elevation": 15}}
    z = zipfile.ZipFile(
        io.BytesIO(
            client.post("/v1/render", json=doc, headers={"Accept": "application/zip"}).content
        )
    )
    sheet = _png(z.read("sprite_sheet.png"))
    assert sheet.shape == (2 * 32, 3 * 40, 4)  # 5 frames: 3 columns, 2 rows
    frames = [_png(z.read(f"frames/{i:03d}/final.png")) for i in range(5)]
    for i, frame in enumerate(frames):
        r, c = divmod(i, 3)
        assert (sheet[r * 32 : (r + 1) * 32, c * 40 : (c + 1) * 40] == frame).all(), i
    assert (sheet[32:, 80:] == 0).all()  # the empty cell
    assert len({f.tobytes() for f in frames}) == 5  # five different sides
    png = client.post("/v1/render", json=doc)
    assert png.headers["content-type"] == "image/png"
    assert (_png(png.content) == sheet).all()  # image/png answers the sheet


def _apng_frames(data: bytes) -> list[np.ndarray]:
    """Every frame of an animated PNG as Pillow composes it, RGBA."""
    from PIL import Image

    im = Image.open(io.BytesIO(data))
    out = []
    for k in range(getattr(im, "n_frames", 1)):
        im.seek(k)
        out.append(np.asarray(im.convert("RGBA")))
    return out


def test_the_animated_png_plays_the_frames(client: TestClient) -> None:
    doc = {**BASE, "turntable": {"frames": 4, "elevation": 10}}
    z = zipfile.ZipFile(
        io.BytesIO(
            client.post("/v1/render", json=doc, headers={"Accept": "application/zip"}).content
        )
    )
    frames = [_png(z.read(f"frames/{i:03d}/final.png")) for i in range(4)]
    r = client.post("/v1/render", json=doc, headers={"Accept": "image/apng"})
    assert r.status_code == 200 and r.headers["content-type"] == "image/apng"
    assert r.content == z.read("animation.png")
    assert r.content[37:41] == b"acTL"  # the animation control chunk, right after IHDR
    played = _apng_frames(r.content)
    assert len(played) == 4
    for got, want in zip(played, frames, strict=True):
        assert (got == want).all()
    again = client.post("/v1/render", json=doc, headers={"Accept": "image/apng"})
    assert again.content == r.content  # deterministic
    # one frame: the plain PNG
    single = client.post("/v1/render", json=BASE, headers={"Accept": "image/apng"})
    assert single.content == client.post("/v1/render", json=BASE).content


def test_the_turntable_circles_at_a_constant_distance(client: TestClient) -> None:
    doc = {**BASE, "turntable": {"frames": 4, "elevation": 30, "azimuth": 10}}
    body = client.post("/v1/render", json=doc, headers={"Accept": "application/json"}).json()
    assert len(body["frames"]) == 4 and body["grid"]["frames"] == 4
    eyes = []
    for k, frame in enumerate(body["frames"]):
        view = np.array(frame["view"])
        eye = -view[:3, :3].T @ view[:3, 3]
        eyes.append(eye)
        back = view[2, :3]  # eye space looks down -z: the row is the direction to the eye
        az, el = math.radians(10 + 90 * k), math.radians(30)
        want = [math.sin(az) * math.cos(el), math.sin(el), math.cos(az) * math.cos(el)]
        np.testing.assert_allclose(back, want, atol=1e-9)
        # several frames: the per-vertex dump only when asked (api.md, sprite sheets)
        assert set(frame["images"]) == {"final"} and frame["vertices"] is None
        assert frame["bounds"] == body["bounds"]
    asked = {**doc, "outputs": {"vertices": True}}
    body = client.post("/v1/render", json=asked, headers={"Accept": "application/json"}).json()
    assert all(frame["vertices"] is not None for frame in body["frames"])
    from renderer import builtins

    lo, hi = builtins.builtin("knot", 2).bounds()
    dists = [float(np.linalg.norm(e - (lo + hi) / 2)) for e in eyes]
    assert max(dists) - min(dists) < 1e-9 * max(dists)


def test_one_program_serves_every_frame(client: TestClient) -> None:
    worker = client.app.state.worker  # type: ignore[attr-defined]
    doc = {**BASE, "stages": [{"preset": "decal"}], "turntable": {"frames": 6}}
    before = worker.renderer.cache.stats.misses
    assert client.post("/v1/render", json=doc).status_code == 200
    assert worker.renderer.cache.stats.misses - before == 1


def test_dumps_of_many_frames_count_against_the_limit(client: TestClient) -> None:
    one = client.post("/v1/render", json=BASE, headers={"Accept": "application/json"})
    assert one.status_code == 200
    many = {**BASE, "turntable": {"frames": 64}, "outputs": {"vertices": True}}  # asked
    r = client.post("/v1/render", json=many, headers={"Accept": "application/json"})
    assert r.status_code == 413 and "outputs" in r.json()["errors"][0]["loc"]


def test_views_and_turntable_together_are_refused(client: TestClient) -> None:
    r = client.post("/v1/render", json={**BASE, "views": VIEWS, "turntable": {"frames": 2}})
    assert r.status_code == 422 and r.json()["errors"][0]["loc"][-1] == "turntable"


def test_the_command_line_writes_frames_and_the_sheet(tmp_path: Path) -> None:

    scene = tmp_path / "turn.json"
    scene.write_text(json.dumps({**BASE, "turntable": {"frames": 3}}))
    r = toonlit("render", str(scene), "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out"
    assert (out / "sprite_sheet.png").is_file() and (out / "frames.json").is_file()
    assert all((out / "frames" / f"{i:03d}" / "final.png").is_file() for i in range(3))
    frames = [_png((out / "frames" / f"{i:03d}" / "final.png").read_bytes()) for i in range(3)]
    assert len(_apng_frames((out / "animation.png").read_bytes())) == 3
    for got, want in zip(_apng_frames((out / "animation.png").read_bytes()), frames, strict=True):
        assert (got == want).all()


def test_the_batch_runner_renders_every_frame(tmp_path: Path) -> None:
    from service.batch import discover, render_task

    src = tmp_path / "scenes"
    src.mkdir()
    (src / "turn.json").write_text(json.dumps({**BASE, "turntable": {"frames": 2}}))
    (task,) = discover(src)
    record = render_task(task, str(tmp_path / "out"))
    assert record["status"] == "done", record
    files = {o["file"] for o in record["outputs"]}
    assert {
        "frames/000/final.png",
        "frames/001/final.png",
        "sprite_sheet.png",
        "animation.png",
    } <= files


# ------------------------------------------------------- directions x animation times (issue 24)


def _walker() -> dict[str, Any]:
    """A skinned, animated model built in bytes: the two-joint arm of the skin tests, its
    elbow swinging 0 -> 80 -> 0 degrees over one second while its root joint walks along +x
    (root motion) and bobs up and down."""
    from tests.gltf_builder import Builder  # noqa: F401  (the arm is built with it)
    from tests.test_gltf_features import _bent_arm, _quat

    b = _bent_arm(0.0)
    times = np.array([0.0, 0.5, 1.0], dtype=np.float32)
    swing = np.array([_quat((0, 0, 1), a) for a in (0.0, 80.0, 0.0)], dtype=np.float32)
    walk = np.array([[0.0, 0.0, 0.0], [0.6, 0.2, 0.0], [1.2, 0.0, 0.0]], dtype=np.float32)
    b.doc["animations"] = [
        {
            "samplers": [
                {"input": b.accessor(times), "output": b.accessor(swing)},
                {"input": b.accessor(times), "output": b.accessor(walk)},
            ],
            "channels": [
                {"sampler": 0, "target": {"node": 2, "path": "rotation"}},
                {"sampler": 1, "target": {"node": 1, "path": "translation"}},
            ],
        }
    ]
    return b.gltf()


DIRECTIONS = [{"azimuth": a, "elevation": 10.0} for a in (0.0, 90.0, 180.0, 270.0)]


def _sheet_doc(**extra: Any) -> dict[str, Any]:
    """The walker on a transparent background, its body opaque (alpha from konst)."""
    return {
        "mesh": {"gltf": _walker()},
        "image": {"width": 48, "height": 48, "background": [0, 0, 0, 0], "cull": "none"},
        "stages": [
            {
                "preset": "passclr",
                "raster": "pair0",
                "alpha": {"a": "zero", "b": "zero", "c": "zero", "d": "konst"},
                "konst": [0, 0, 0, 255],
            }
        ],
        **extra,
    }


def test_directions_by_times_equal_the_single_renders_and_decode_once(
    gl: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    from renderer.gltf import container
    from schemas.parse import parse_scene
    from service.render import render_frames

    reads: dict[Any, int] = {}
    real = container.Gltf._accessor

    def counted(self: Any, i: Any, **kw: Any) -> Any:
        reads[i] = reads.get(i, 0) + 1
        return real(self, i, **kw)

    monkeypatch.setattr(container.Gltf, "_accessor", counted)
    # the centre pivot: the ground pivot (the default with times) frames a sheet about its root
    many = _sheet_doc(
        views=DIRECTIONS, animation={"frames": 4}, framing="each", sheet={"pivot": "center"}
    )
    results, _ = render_frames(parse_scene(many), renderer=gl)
    assert len(results) == 16
    assert reads and set(reads.values()) == {1}, reads  # every accessor decoded once
    times = [0.0, 0.25, 0.5, 0.75]
    for d, view in enumerate(DIRECTIONS):
        for j, t in enumerate(times):
            single = _sheet_doc(views=[view], animation={"time": t}, framing="each")
            (alone,), _ = render_frames(parse_scene(single), renderer=gl)
            frame = results[d * 4 + j]  # rows are directions, columns times
            assert (frame.scene.direction, frame.scene.time) == (d, t)
            assert frame.images["final"] == alone.images["final"], (d, t)


def test_shared_framing_holds_the_camera_across_a_walk_cycle(gl: Any) -> None:
    from renderer.images import decode_image as decode
    from schemas.parse import parse_scene
    from service.render import render_frames

    doc = parse_scene(_sheet_doc(views=DIRECTIONS, animation={"frames": 8}))
    assert doc.shared_framing()  # the default with several times
    results, _ = render_frames(doc, renderer=gl)
    for d in range(4):
        row = [r.scene.camera for r in results[d * 8 : d * 8 + 8]]
        for cam in row[1:]:
            np.testing.assert_array_equal(cam.view, row[0].view)
            np.testing.assert_array_equal(cam.projection, row[0].projection)
    for r in results:
        alpha = decode(r.images["final"], ("final",))[:, :, 3]
        # the arm is a flat strip in the xy plane: seen from the side (90, 270) it is edge-on
        assert alpha.any() or r.scene.direction in (1, 3), "the figure is in the frame"
        border = np.concatenate([alpha[0], alpha[-1], alpha[:, 0], alpha[:, -1]])
        assert not border.any(), "the figure touches the cell border"
    # each frame fitted alone moves the camera as the figure walks: the default the sheet beats
    each = parse_scene(_sheet_doc(views=DIRECTIONS[:1], animation={"frames": 8}, framing="each"))
    alone, _ = render_frames(each, renderer=gl)
    assert not np.array_equal(alone[0].scene.camera.view, alone[4].scene.camera.view)


def test_a_sheet_of_times_lays_rows_by_direction(client: TestClient) -> None:
    doc = _sheet_doc(views=DIRECTIONS[:2], animation={"times": [0.0, 0.3, 0.6]})
    r = client.post("/v1/render", json=doc, headers={"Accept": "application/zip"})
    assert r.status_code == 200, r.text
    z = zipfile.ZipFile(io.BytesIO(r.content))
    meta = json.loads(z.read("frames.json"))
    assert meta["grid"]["columns"] == 3 and meta["grid"]["rows"] == 2
    assert [(f["row"], f["column"], f["direction"], f["time"]) for f in meta["frames"]] == [
        (d, j, d, t) for d in range(2) for j, t in enumerate([0.0, 0.3, 0.6])
    ]
    lo, hi = np.array(meta["bounds"]["min"]), np.array(meta["bounds"]["max"])
    assert (hi >= lo).all() and (hi - lo)[:2].min() > 0  # the flat arm has no depth
    assert "frames/000/vertices.json" not in z.namelist()  # the dump only when asked
    sheet = decode_image(z.read("sprite_sheet.png"), ("sheet",))
    assert sheet.shape[:2] == (2 * 48, 3 * 48)


def test_too_many_directions_by_times_is_refused_naming_the_field(client: TestClient) -> None:
    # past the schema's 512 (64 directions x 16 times): a 422 naming the field
    doc = _sheet_doc(turntable={"frames": 64}, animation={"frames": 16})
    r = client.post("/v1/render", json=doc)
    assert r.status_code == 422
    assert r.json()["errors"][0]["loc"][-2:] == ["animation", "frames"]
    assert "1024 frames" in r.json()["detail"]
    both = client.post("/v1/render", json=_sheet_doc(animation={"time": 0.5, "frames": 4}))
    assert both.status_code == 422 and "time and frames" in both.json()["detail"]


# The Aseprite / TexturePacker JSON-array layout, as its published description gives it (the
# "--format json-array" export: frames[] of filename, frame, rotated, trimmed,
# spriteSourceSize, sourceSize and duration in ms; meta with image, size, format, scale and
# frameTags of name, from, to and direction), written here from that description.
_RECT = {
    "type": "object",
    "required": ["x", "y", "w", "h"],
    "properties": {k: {"type": "integer", "minimum": 0} for k in "xywh"},
}
_SIZE = {
    "type": "object",
    "required": ["w", "h"],
    "properties": {k: {"type": "integer", "minimum": 1} for k in "wh"},
}
ASEPRITE_ARRAY = {
    "type": "object",
    "required": ["frames", "meta"],
    "properties": {
        "frames": {
            "type": "array",
            "minItems": 1,
            "items": {
                "type": "object",
                "required": [
                    "filename",
                    "frame",
                    "rotated",
                    "trimmed",
                    "spriteSourceSize",
                    "sourceSize",
                    "duration",
                ],
                "properties": {
                    "filename": {"type": "string"},
                    "frame": _RECT,
                    "rotated": {"type": "boolean"},
                    "trimmed": {"type": "boolean"},
                    "spriteSourceSize": _RECT,
                    "sourceSize": _SIZE,
                    "duration": {"type": "integer", "minimum": 1},
                },
            },
        },
        "meta": {
            "type": "object",
            "required": ["image", "size", "format", "scale", "frameTags"],
            "properties": {
                "image": {"type": "string"},
                "size": _SIZE,
                "format": {"type": "string"},
                "scale": {"type": "string"},
                "frameTags": {
                    "type": "array",
                    "items": {
                        "type": "object",
                        "required": ["name", "from", "to", "direction"],
                        "properties": {
                            "name": {"type": "string"},
                            "from": {"type": "integer", "minimum": 0},
                            "to": {"type": "integer", "minimum": 0},
                            "direction": {"enum": ["forward", "reverse", "pingpong"]},
                        },
                    },
                },
            },
        },
    },
}


def test_the_sheet_json_is_the_aseprite_array_layout_with_the_clips_timing(
    client: TestClient,
) -> None:
    import jsonschema
    from PIL import Image

    # front and back: from the side the flat arm is edge-on, and its blank frames would merge
    doc = _sheet_doc(views=DIRECTIONS[::2], animation={"times": [0.0, 0.3, 0.6, 0.7]})
    r = client.post("/v1/render", json=doc, headers={"Accept": "application/zip"})
    assert r.status_code == 200, r.text
    z = zipfile.ZipFile(io.BytesIO(r.content))
    sheet = json.loads(z.read("sheet.json"))
    jsonschema.validate(sheet, ASEPRITE_ARRAY)
    image = decode_image(z.read(sheet["meta"]["image"]), ("sheet",))
    assert [image.shape[1], image.shape[0]] == [
        sheet["meta"]["size"]["w"],
        sheet["meta"]["size"]["h"],
    ]
    meta = json.loads(z.read("frames.json"))
    for f, cell in zip(sheet["frames"], meta["frames"], strict=True):
        rect = f["frame"]
        assert (rect["x"], rect["y"]) == (cell["column"] * 48, cell["row"] * 48)
        own = decode_image(z.read(f"frames/{cell['index']:03d}/final.png"), ("final",))
        np.testing.assert_array_equal(
            image[rect["y"] : rect["y"] + rect["h"], rect["x"] : rect["x"] + rect["w"]], own
        )
    # the clip's own timing: the gaps between the sampled times, the last one repeating
    assert [f["duration"] for f in sheet["frames"]] == [300, 300, 100, 100] * 2
    # tags <clip>_<direction>: the walker's clip has no name (clip0); the front and the back
    assert sheet["meta"]["frameTags"] == [
        {"name": "clip0_S", "from": 0, "to": 3, "direction": "forward"},
        {"name": "clip0_N", "from": 4, "to": 7, "direction": "forward"},
    ]
    # frames named as Aseprite's {frame} item filename writes them: Phaser looks them up so
    assert [f["filename"] for f in sheet["frames"]] == [str(i) for i in range(8)]
    for d in range(2):
        apng = Image.open(io.BytesIO(z.read(f"animation_{d:02d}.png")))
        assert apng.n_frames == 4
        played = []
        for k in range(apng.n_frames):
            apng.seek(k)
            played.append(apng.info["duration"])
        assert played == [300, 300, 100, 100]
    body = client.post("/v1/render", json=doc, headers={"Accept": "application/json"}).json()
    assert body["sheet"] == sheet


def test_in_place_holds_the_roots_horizontal_position(gl: Any) -> None:
    from schemas.parse import parse_scene
    from service.render import render_frames

    def feet(**animation: Any) -> np.ndarray:
        doc = parse_scene(_sheet_doc(animation={"frames": 4, **animation}))
        results, _ = render_frames(doc, renderer=gl)
        return np.array([r.scene.mesh.positions[0] for r in results])  # the arm's foot

    walking, still = feet(), feet(in_place=True)
    assert np.ptp(walking[:, 0]) > 0.5  # root motion: 0 -> 0.6 -> 1.2 along x
    np.testing.assert_array_equal(still[:, 0], still[0, 0])  # held
    np.testing.assert_array_equal(still[:, 2], still[0, 2])
    np.testing.assert_allclose(still[:, 1], walking[:, 1])  # the bob is kept
    assert np.ptp(still[:, 1]) > 0.1


def test_pixels_per_unit_fixes_the_scale_across_models(client: TestClient) -> None:
    """An orthographic camera with pixels_per_unit: a world unit spans that many pixels
    whatever the model's size, so that characters of one game share one scale."""
    from schemas.parse import SceneInvalid, parse_scene

    for name in ("cube", "sphere"):
        doc = {
            "mesh": {"builtin": name, "detail": 3},
            "image": {"width": 64, "height": 64, "background": [0, 0, 0, 0]},
            "camera": {"projection": "orthographic", "view": "front", "pixels_per_unit": 20.0},
            "stages": [
                {
                    "preset": "passclr",
                    "alpha": {"a": "zero", "b": "zero", "c": "zero", "d": "konst"},
                    "konst": [0, 0, 0, 255],
                }
            ],
            "outputs": {"vertices": False},
        }
        body = client.post("/v1/render", json=doc, headers={"Accept": "application/json"}).json()
        assert body["camera"]["projection"][1][1] == pytest.approx(2 * 20.0 / 64)
        alpha = decode_image(base64.b64decode(body["images"]["final"]), ("f",))[:, :, 3]
        rows = np.flatnonzero(alpha.any(axis=1))
        lo, hi = body["bounds"]["min"], body["bounds"]["max"]
        # the model's height in pixels: 20 a unit, whatever the model
        assert abs((rows[-1] - rows[0] + 1) - 20.0 * (hi[1] - lo[1])) <= 1.0, name
    for bad in (
        {"pixels_per_unit": 10.0},
        {"projection": "orthographic", "pixels_per_unit": 10.0, "ortho_height": 3.0},
    ):
        with pytest.raises(SceneInvalid) as e:
            parse_scene({"mesh": {"builtin": "cube"}, "camera": bad})
        assert e.value.errors[0]["loc"][-1] == "pixels_per_unit"


def test_sheet_columns_padding_trim_and_pivot(client: TestClient) -> None:
    """The sheet laid out as asked, checked on pixels: every cell is its frame's final image
    cropped to the union of all frames' content, at its padded place, and sheet.json says so."""
    import jsonschema

    base = _sheet_doc(views=DIRECTIONS[::2], animation={"times": [0.0, 0.4, 0.8]})
    # the same pivot in both: the default with times, ground, frames the sheet about its root
    plain = client.post(
        "/v1/render",
        json={**base, "sheet": {"pivot": "bottom_center"}},
        headers={"Accept": "application/zip"},
    )
    laid = {**base, "sheet": {"columns": 2, "padding": 3, "trim": True, "pivot": "bottom_center"}}
    r = client.post("/v1/render", json=laid, headers={"Accept": "application/zip"})
    assert plain.status_code == 200 and r.status_code == 200, r.text
    z0, z = zipfile.ZipFile(io.BytesIO(plain.content)), zipfile.ZipFile(io.BytesIO(r.content))
    finals = [decode_image(z0.read(f"frames/{i:03d}/final.png"), ("f",)) for i in range(6)]
    seen = np.zeros((48, 48), dtype=bool)
    for img in finals:
        seen |= img[:, :, 3] > 0
    ys, xs = np.flatnonzero(seen.any(axis=1)), np.flatnonzero(seen.any(axis=0))
    x0, y0, w, h = xs[0], ys[0], xs[-1] - xs[0] + 1, ys[-1] - ys[0] + 1
    assert (w, h) != (48, 48)  # there is something to trim
    sheet = json.loads(z.read("sheet.json"))
    jsonschema.validate(sheet, ASEPRITE_ARRAY)
    image = decode_image(z.read("sprite_sheet.png"), ("sheet",))
    assert image.shape[:2] == (3 + 3 * (h + 3), 3 + 2 * (w + 3))  # 6 frames in 2 columns
    for i, f in enumerate(sheet["frames"]):
        rect = f["frame"]
        assert (rect["x"], rect["y"]) == (3 + (i % 2) * (w + 3), 3 + (i // 2) * (h + 3))
        assert f["trimmed"] is True and f["sourceSize"] == {"w": 48, "h": 48}
        assert f["spriteSourceSize"] == {"x": x0, "y": y0, "w": w, "h": h}
        assert f["pivot"] == {"x": 0.5, "y": 1.0}
        cell = image[rect["y"] : rect["y"] + h, rect["x"] : rect["x"] + w]
        np.testing.assert_array_equal(cell, finals[i][y0 : y0 + h, x0 : x0 + w])
    # the padding is transparent
    assert not image[:3].any() and not image[:, :3].any()


@pytest.mark.parametrize(
    ("patch", "loc"),
    [
        ({"animation": {"times": []}}, "animation"),
        ({"animation": {"times": [0.0] * 513}}, "animation"),
        ({"animation": {"times": ["0.5"]}}, "animation"),  # strict: a string is no number
        ({"animation": {"frames": 0}}, "animation"),
        ({"animation": {"frames": 513}}, "animation"),
        ({"animation": {"frames": 2, "in_place": "yes"}}, "animation"),
        ({"framing": "tight"}, "framing"),
        ({"sheet": {"columns": 0}}, "sheet"),
        ({"sheet": {"columns": 513}}, "sheet"),
        ({"sheet": {"padding": 65}}, "sheet"),
        ({"sheet": {"pivot": [1.5, 0.0]}}, "sheet"),
        ({"sheet": {"pivot": "top"}}, "sheet"),
        ({"sheet": {"fps": 0}}, "sheet"),
        ({"camera": {"projection": "orthographic", "pixels_per_unit": 0}}, "camera"),
        ({"mesh": {"model": "sha256:" + "0" * 63}}, "mesh"),
    ],
)
def test_new_fields_at_their_extremes_are_a_4xx_naming_the_field(
    client: TestClient, patch: dict[str, Any], loc: str
) -> None:
    r = client.post("/v1/render", json={**_sheet_doc(), **patch})
    assert 400 <= r.status_code < 500, r.text
    assert r.json()["errors"][0]["loc"][0] == loc


@pytest.mark.parametrize(
    "patch",
    [
        {"animation": {"times": [-1e6, 1e6]}, "views": DIRECTIONS[:1]},  # clamped, warned
        {"animation": {"frames": 64}},
        {"animation": {"frames": 1, "in_place": True}},
        {"sheet": {"columns": 64, "padding": 64, "trim": True, "pivot": [1.0, 0.0]}},
        {"sheet": {"fps": 1000}, "animation": {"frames": 2}},
        {"framing": "shared", "views": DIRECTIONS},
        {"pixel_art": {"downscale": 8, "palette": 256, "alpha_threshold": 0}},
    ],
)
def test_new_fields_at_their_extremes_render(client: TestClient, patch: dict[str, Any]) -> None:
    r = client.post("/v1/render", json={**_sheet_doc(), **patch})
    assert r.status_code == 200, r.text


def test_a_sheets_outline_defaults_to_lines_and_fps_overrides_the_clip(
    client: TestClient,
) -> None:
    from schemas.parse import parse_scene

    doc = _sheet_doc(animation={"frames": 4}, outline={"width": 1.0}, sheet={"fps": 8})
    assert parse_scene(doc).outline.method == "lines"  # type: ignore[union-attr]
    single = {k: v for k, v in doc.items() if k not in ("turntable", "views")}
    assert parse_scene({**single, "animation": {"time": 0.2}}).outline.method == "hull"  # type: ignore[union-attr]
    looked = {
        "mesh": doc["mesh"],
        "animation": {"time": 0.2},
        "outline": {"width": 1.0},
        "look": {"kind": "cel"},
    }
    assert parse_scene(looked).outline.method == "lines"  # type: ignore[union-attr]
    kept = {**doc, "outline": {"width": 1.0, "method": "hull"}}
    assert parse_scene(kept).outline.method == "hull"  # type: ignore[union-attr]
    r = client.post("/v1/render", json=doc, headers={"Accept": "application/zip"})
    sheet = json.loads(zipfile.ZipFile(io.BytesIO(r.content)).read("sheet.json"))
    assert {f["duration"] for f in sheet["frames"]} == {125}
