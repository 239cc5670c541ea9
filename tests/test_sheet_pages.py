"""Several clips in one atlas, sheet pages within sheet.max_size, and the normal and depth maps
(issue 35), through the real HTTP app; the engines (Phaser 3, PixiJS 8, Godot 3) load a sheet
of several pages with a normal map with their own loaders."""

from __future__ import annotations

import io
import json
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from renderer.images import decode_image
from service.http.app import create_app
from service.settings import Settings
from tests.paths import ASSETS
from tests.test_engines import PHASER, PIXI, _run, _tres, engines, run_godot3  # noqa: F401
from tests.test_preview import browser  # noqa: F401 - the fixture

ROBOT = ASSETS / "RobotExpressive.glb"  # the shared assets, found as every test finds them
CLIPS = [{"name": "Walking", "frames": 3}, {"name": "Running", "times": [0.0, 0.1, 0.2]}]


@pytest.fixture(scope="module")
def client() -> Any:
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        yield c


def _post(client: TestClient, doc: dict[str, Any], accept: str = "application/zip") -> Any:
    return client.post(
        "/v1/render",
        files={
            "scene": (None, json.dumps(doc), "application/json"),
            "mesh": ("robot.glb", ROBOT.read_bytes(), "model/gltf-binary"),
        },
        headers={"Accept": accept},
    )


def _robot_doc(**sheet: Any) -> dict[str, Any]:
    return {
        "image": {"width": 32, "height": 32},
        "animation": {"clips": CLIPS, "in_place": True},
        "turntable": {"frames": 4},
        "sheet": sheet,
    }


@pytest.fixture(scope="module")
def paged(client: TestClient) -> dict[str, bytes]:
    """Two clips of RobotExpressive, 4 directions, 3 times each (24 cells of 32 px) within
    128 px pages (16 cells a page, a clip's direction a row): two pages, with both maps."""
    r = _post(client, _robot_doc(max_size=128, padding=0, maps=["normal", "depth"]))
    assert r.status_code == 200, r.text[:400]
    z = zipfile.ZipFile(io.BytesIO(r.content))
    return {name: z.read(name) for name in z.namelist()}


def _png(data: bytes) -> np.ndarray:
    return decode_image(data, ("x",))


def test_clips_share_one_atlas_tagged_by_clip_and_direction(paged: dict[str, bytes]) -> None:
    frames = json.loads(paged["frames.json"])
    assert frames["grid"]["pages"] == 2 and frames["grid"]["frames"] == 24
    tags = [
        t
        for name in ("sheet.json", "sheet_2.json")
        for t in json.loads(paged[name])["meta"]["frameTags"]
    ]
    names = [t["name"] for t in tags]
    assert names == [f"{c}_{d}" for c in ("Walking", "Running") for d in ("S", "W", "N", "E")]
    # each clip's direction a row of its own, its times along it
    for f in frames["frames"]:
        k = f["index"]
        assert f["clip"] == ("Walking" if k < 12 else "Running")
        assert f["column"] == k % 3
        assert (f["page"], f["row"]) == (1 + k // 12, (k % 12) // 3)


def test_pages_stay_within_max_size_and_every_format_names_them(paged: dict[str, bytes]) -> None:
    frames = json.loads(paged["frames.json"])
    for page in ("sprite_sheet.png", "sprite_sheet_2.png"):
        h, w = _png(paged[page]).shape[:2]
        assert w <= 128 and h <= 128
    # every cell of a page's sheet.json is the frame's own final image
    for name, image, first in (
        ("sheet.json", "sprite_sheet.png", 0),
        ("sheet_2.json", "sprite_sheet_2.png", 12),
    ):
        sheet = json.loads(paged[name])
        assert sheet["meta"]["image"] == image
        assert sheet["meta"]["normal_map"] == image.replace("sheet", "sheet_normal", 1)
        page = _png(paged[image])
        for i, f in enumerate(sheet["frames"]):
            assert f["filename"] == str(i)
            r = f["frame"]
            own = _png(paged[f"frames/{first + i:03d}/final.png"])
            assert np.array_equal(page[r["y"] : r["y"] + r["h"], r["x"] : r["x"] + r["w"]], own)
        assert frames["frames"][first]["page"] == (1 if first == 0 else 2)
    pixi = json.loads(paged["sheet.pixi.json"])
    assert pixi["meta"]["related_multi_packs"] == ["sheet_2.pixi.json"]
    assert json.loads(paged["sheet_2.pixi.json"])["meta"]["image"] == "sprite_sheet_2.png"
    for tres in ("sheet.tres", "sheet.godot3.tres"):
        text = paged[tres].decode()
        for image in ("sprite_sheet.png", "sprite_sheet_2.png", "sprite_sheet_normal_2.png"):
            assert f'path="res://{image}"' in text, (tres, image)


def test_the_ground_pivot_holds_over_every_clip_direction_and_time(
    paged: dict[str, bytes],
) -> None:
    pivots = {
        (f["pivot"]["x"], f["pivot"]["y"])
        for name in ("sheet.json", "sheet_2.json")
        for f in json.loads(paged[name])["frames"]
    }
    xs = [p[0] * 32 for p in pivots]
    ys = [p[1] * 32 for p in pivots]
    assert max(xs) - min(xs) <= 0.5 and max(ys) - min(ys) <= 0.5, pivots


def test_normal_map_faces_the_viewer_and_depth_is_16_bit(client: TestClient) -> None:
    """A sphere seen from every side: its left half points left (R < 128), its upper half up
    (G > 128), its middle at the viewer (B near 255); the map's alpha is the sprite's. The
    depth sheet is 16-bit, nearest at the sphere's middle, 65535 on the background."""
    doc = {
        "mesh": {"builtin": "sphere"},
        "image": {"width": 64, "height": 64},
        "turntable": {"frames": 4, "elevation": 0.0},
        "sheet": {"maps": ["normal", "depth"]},
    }
    r = client.post("/v1/render", json=doc, headers={"Accept": "application/zip"})
    assert r.status_code == 200, r.text[:300]
    z = zipfile.ZipFile(io.BytesIO(r.content))
    sheet = _png(z.read("sprite_sheet.png"))
    normal = _png(z.read("sprite_sheet_normal.png"))
    depth_png = Image.open(io.BytesIO(z.read("sprite_sheet_depth.png")))
    assert depth_png.mode == "I;16"
    depth = np.array(depth_png)
    assert normal.shape == sheet.shape and depth.shape == sheet.shape[:2]
    assert np.array_equal(normal[..., 3], sheet[..., 3])
    cell = normal[:64, :64].astype(int)
    inside = cell[..., 3] > 0
    ys, xs = np.nonzero(inside)
    cx, cy = xs.mean(), ys.mean()
    left = inside & (np.arange(64)[None, :] < cx - 4)
    up = inside & (np.arange(64)[:, None] < cy - 4)
    assert (cell[..., 0][left] < 128).mean() > 0.95
    assert (cell[..., 1][up] > 128).mean() > 0.95
    assert cell[int(cy), int(cx), 2] > 245
    d = depth[:64, :64].astype(int)
    assert (d[~inside] == 65535).all()
    assert d[int(cy), int(cx)] == d[inside].min() or d[int(cy), int(cx)] < np.median(d[inside])


def test_a_png_answer_of_several_pages_is_refused(client: TestClient) -> None:
    r = _post(client, _robot_doc(max_size=128), accept="image/png")
    assert r.status_code == 422
    assert r.headers["content-type"] == "application/problem+json"
    body = r.json()
    assert body["errors"][0]["loc"] == ["sheet", "max_size"]
    assert "2 pages" in body["detail"]


WALKING = 10  # RobotExpressive's clips: Dance, Death, Idle, ..., Walking (10), WalkJump, ...


@pytest.mark.parametrize(
    ("animation", "loc", "words"),
    [
        ({"clips": [{"name": "Moonwalk", "frames": 2}]}, ["animation", "clips", 0, "name"], "'Walking'"),
        ({"clips": [{"index": 99, "frames": 2}]}, ["animation", "clips", 0, "index"], "14"),
        ({"clips": [CLIPS[0], {"index": WALKING, "frames": 2}]}, ["animation", "clips", 1], "again"),
        ({"clips": [{"name": "Walking"}]}, ["animation", "clips", 0], "frames or its times"),
        ({"clips": [{"frames": 2}]}, ["animation", "clips", 0], "name or its index"),
        ({"clips": [{"index": 1, "frames": 2}], "frames": 3}, ["animation"], "leave out frames"),
        ({"clips": [{"index": 1, "frames": 2}, {"index": 1, "times": [0]}]}, ["animation"], "same"),
        ({"clips": [{"index": 0, "frames": 200}, {"index": 1, "frames": 200}]},
         ["animation", "clips"], "512"),
    ],
)  # fmt: skip
def test_bad_clips_are_422s_naming_the_field(
    client: TestClient, animation: dict[str, Any], loc: list[Any], words: str
) -> None:
    doc = {"image": {"width": 16, "height": 16}, "animation": animation, "turntable": {"frames": 2}}
    r = _post(client, doc)
    assert r.status_code == 422, r.text[:300]
    err = r.json()["errors"][0]
    assert err["loc"] == loc and words in err["msg"], err


@pytest.mark.parametrize(
    ("sheet", "loc"),
    [
        ({"max_size": 8}, ["sheet", "max_size"]),
        ({"max_size": 20000}, ["sheet", "max_size"]),
        ({"max_size": 40}, ["sheet", "max_size"]),  # a 32 px cell and its padding of 5
        ({"maps": ["normal", "normal"]}, ["sheet", "maps"]),
        ({"maps": ["height"]}, ["sheet", "maps", 0]),
    ],
)
def test_bad_sheet_fields_are_422s(
    client: TestClient, sheet: dict[str, Any], loc: list[Any]
) -> None:
    doc = {
        "mesh": {"builtin": "sphere"},
        "image": {"width": 32, "height": 32},
        "turntable": {"frames": 2},
        "sheet": {"padding": 5, **sheet},
    }
    r = client.post("/v1/render", json=doc)
    assert r.status_code == 422, r.text[:300]
    assert r.json()["errors"][0]["loc"][: len(loc)] == loc


def test_eight_directions_of_three_clips_of_twelve_frames_fit_the_frame_limit() -> None:
    from schemas.scene import Scene

    doc = Scene.model_validate(
        {
            "mesh": {"glb": "AAAA"},
            "turntable": {"frames": 8},
            "animation": {"clips": [{"index": k, "frames": 12} for k in range(3)]},
        }
    )
    assert doc.frame_count() == 288


# ------------------------------------------------------------------------------------- engines

PHASER_PAGES = """async () => new Promise((resolve, reject) => {
  new Phaser.Game({
    type: Phaser.HEADLESS, width: 64, height: 64, banner: false, audio: {noAudio: true},
    scene: {
      preload() {
        this.load.aseprite('p1', '/sheet/sprite_sheet.png', '/sheet/sheet.json');
        this.load.aseprite('p2', '/sheet/sprite_sheet_2.png', '/sheet/sheet_2.json');
      },
      create() {
        try {
          const out = [];
          for (const key of ['p1', 'p2']) {
            for (const a of this.anims.createFromAseprite(key)) {
              out.push({key: a.key, page: key, cells: a.frames.map(f => [f.frame.cutX, f.frame.cutY])});
            }
          }
          resolve(out);
        } catch (e) { reject(String(e)); }
      },
    },
  });
})"""

PIXI_PAGES = """async () => {
  const sheet = await PIXI.Assets.load('/sheet/sheet.pixi.json');
  const out = [];
  for (const s of [sheet, ...(sheet.linkedSheets || [])]) {
    for (const [key, textures] of Object.entries(s.animations)) {
      out.push({key, image: s.textureSource.label || s.data.meta.image,
                cells: textures.map(t => [t.frame.x, t.frame.y])});
    }
  }
  return out;
}"""


def _cells_by_tag(paged: dict[str, bytes]) -> dict[str, list[list[int]]]:
    out = {}
    for name in ("sheet.json", "sheet_2.json"):
        sheet = json.loads(paged[name])
        for t in sheet["meta"]["frameTags"]:
            frames = sheet["frames"][t["from"] : t["to"] + 1]
            out[t["name"]] = [[f["frame"]["x"], f["frame"]["y"]] for f in frames]
    return out


def test_phaser_plays_the_tags_of_every_page(engines: Any, paged: dict[str, bytes]) -> None:  # noqa: F811
    got = _run(engines, PHASER, paged, PHASER_PAGES)
    want = _cells_by_tag(paged)
    assert {a["key"]: a["cells"] for a in got} == want
    assert {a["key"] for a in got if a["page"] == "p2"} == {
        k for k in want if k.startswith("Running")
    }


def test_pixi_loads_the_linked_pages(engines: Any, paged: dict[str, bytes]) -> None:  # noqa: F811
    got = _run(engines, PIXI, paged, PIXI_PAGES)
    assert {a["key"]: a["cells"] for a in got} == _cells_by_tag(paged)


GODOT3_PAGES = """extends SceneTree

func _init():
\tvar frames = ResourceLoader.load("res://sheet.godot3.tres")
\tif frames == null:
\t\tquit(1)
\t\treturn
\tfor name in frames.get_animation_names():
\t\tvar cells = []
\t\tfor k in range(frames.get_frame_count(name)):
\t\t\tvar t = frames.get_frame(name, k)
\t\t\tcells.append([t.region.position.x, t.region.position.y, t.atlas.resource_path])
\t\tprint("ANIM ", to_json({"name": name, "cells": cells}))
\tquit(0)
"""


def test_godot3_loads_every_page_and_its_normal_map(
    paged: dict[str, bytes], tmp_path: Path
) -> None:
    """Godot 3 reads `<tag>_normal` as `<tag>`'s normal map (SpriteFrames): each tag's frames
    are regions of their page, each normal frame the same region of the page's normal sheet."""
    files = {
        name: data
        for name, data in paged.items()
        if name.startswith("sprite_sheet") or name == "sheet.godot3.tres"
    }
    anims, _ = run_godot3(files, GODOT3_PAGES, tmp_path)
    got = {a["name"]: a["cells"] for a in anims}
    want = _cells_by_tag(paged)
    assert sorted(got) == sorted([*want, *(f"{k}_normal" for k in want)])
    for tag, cells in want.items():
        page = "sprite_sheet.png" if tag.startswith("Walking") else "sprite_sheet_2.png"
        assert [c[:2] for c in got[tag]] == cells
        assert {c[2] for c in got[tag]} == {f"res://{page}"}
        assert [c[:2] for c in got[f"{tag}_normal"]] == cells
        assert {c[2] for c in got[f"{tag}_normal"]} == {
            f"res://{page.replace('sheet', 'sheet_normal', 1)}"
        }


def test_sheet_tres_draws_a_page_with_its_normal_map_through_a_canvas_texture(
    paged: dict[str, bytes],
) -> None:
    """Godot 4's grammar (test_engines._tres): each page with a normal map is a CanvasTexture
    of its sheet and normal sheet, which that page's AtlasTextures draw."""
    sections, problems = _tres(paged["sheet.tres"].decode())
    assert not problems, problems
    head = sections[0][1]
    ext = {
        s[1]["id"].strip('"'): s[1]["path"].strip('"') for s in sections if s[0] == "ext_resource"
    }
    subs = [s for s in sections if s[0] == "sub_resource"]
    assert int(head["load_steps"]) == len(ext) + len(subs) + 1
    canvases = {}
    for _, attrs, props in subs:
        if attrs["type"] == '"CanvasTexture"':
            d = re.fullmatch(r'ExtResource\("(\d+)"\)', props["diffuse_texture"])
            n = re.fullmatch(r'ExtResource\("(\d+)"\)', props["normal_texture"])
            assert d and n
            canvases[attrs["id"].strip('"')] = (ext[d.group(1)], ext[n.group(1)])
    assert sorted(canvases.values()) == [
        ("res://sprite_sheet.png", "res://sprite_sheet_normal.png"),
        ("res://sprite_sheet_2.png", "res://sprite_sheet_normal_2.png"),
    ]
    atlases = [p["atlas"] for _, a, p in subs if a["type"] == '"AtlasTexture"']
    assert len(atlases) == 24
    assert {re.fullmatch(r'SubResource\("([^"]+)"\)', a).group(1) for a in atlases} == set(  # type: ignore[union-attr]
        canvases
    )


# ----------------------------------------------------------------------------- the light


def _shadow_shares(client: TestClient, doc: dict[str, Any]) -> list[float]:
    """Each direction's share of the sphere's covered pixels in the cel look's shadow band
    (darker than the lit band's white)."""
    r = client.post("/v1/render", json=doc, headers={"Accept": "application/zip"})
    assert r.status_code == 200, r.text[:300]
    z = zipfile.ZipFile(io.BytesIO(r.content))
    shares = []
    for i in range(doc["turntable"]["frames"]):
        img = _png(z.read(f"frames/{i:03d}/final.png")).astype(int)
        covered = img[..., 3] > 0
        dark = covered & (img[..., :3].sum(axis=2) < 3 * 250)
        shares.append(dark.sum() / covered.sum())
    return shares


def test_a_sheets_light_turns_with_the_camera(client: TestClient) -> None:
    """The cel look on a sphere turned about: with its default, camera-relative light every
    direction shows the same share of shadow; the same light fixed in the world leaves the
    back view mostly in shadow. A sheet's own default light (no look) turns too."""
    base = {
        "mesh": {"builtin": "sphere"},
        "image": {"width": 48, "height": 48},
        "turntable": {"frames": 4, "elevation": 0},
    }
    view = _shadow_shares(client, {**base, "look": {"kind": "cel"}})
    assert max(view) - min(view) < 0.03, view
    world_light = {"direction": [0.6, -0.7, -0.9], "space": "world"}
    world = _shadow_shares(client, {**base, "look": {"kind": "cel", "light": world_light}})
    assert world[2] > world[0] + 0.3, world  # the back (N) in shadow, the front lit
    r = client.post(
        "/v1/render", json={**base, "look": {"kind": "cel"}}, headers={"Accept": "application/json"}
    )
    assert r.json()["scene"]["lights"] == [
        {"kind": "directional", "space": "view", "direction": [0.6, -0.7, -0.9]}
    ]
    ramp = {"texgens": [{"source": "color0"}], "stages": [{"preset": "replace"}],
            "textures": [{"rows": [[[60, 60, 60, 255], [255, 255, 255, 255]]]}]}  # fmt: skip
    plain = _shadow_shares(client, {**base, **ramp})
    assert max(plain) - min(plain) < 0.03, plain
