"""Sheets that game engines play as they are (issue 35): Phaser 3 and PixiJS 8, as fetched by
scripts/fetch_engines.py, load a sheet zip's files in headless Chromium with their own loaders
and no code of ours (Phaser's load.aseprite + anims.createFromAseprite, PixiJS's Assets.load),
and every tag plays the cells toonlit laid out, in order, at the clip's durations."""

from __future__ import annotations

import base64
import io
import json
import shutil
import zipfile
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.bench.frames import walker_glb
from service.http.app import create_app
from service.settings import Settings
from tests.conftest import ROOT
from tests.test_preview import CHROMIUM, browser  # noqa: F401 - the fixture

ENGINES = ROOT / "tests" / ".engines"
PHASER = ENGINES / "phaser-3.90.0" / "phaser.min.js"
PIXI = ENGINES / "pixi.js-8.23.0" / "pixi.min.js"
ORIGIN = "http://toonlit.test"

PAGE = """<!doctype html><html><body><script src="/engine.js"></script></body></html>"""

# Phaser's own loader and animation manager; the clock stepped by hand, a frame's time at once
PHASER_RUN = """async () => {
  const out = await new Promise((resolve, reject) => {
    new Phaser.Game({
      type: Phaser.HEADLESS, width: 64, height: 64, banner: false, audio: {noAudio: true},
      scene: {
        preload() { this.load.aseprite('walker', '/sheet/sprite_sheet.png', '/sheet/sheet.json'); },
        create() {
          try {
            const anims = this.anims.createFromAseprite('walker');
            const sprite = this.add.sprite(0, 0, 'walker');
            const tags = anims.map(a => {
              // looped, the engine's clock stepped a millisecond at a time: how long each
              // frame shows, until the first comes round again
              sprite.play({key: a.key, repeat: -1});
              const shown = [], times = [];
              let held = 0, at = sprite.anims.currentFrame;
              while (times.length < a.frames.length && held < 100000) {
                sprite.anims.update(0, 1);
                held += 1;
                if (sprite.anims.currentFrame !== at) {
                  shown.push(at.textureFrame);
                  times.push(held);
                  held = 0;
                  at = sprite.anims.currentFrame;
                }
              }
              const cells = a.frames.map(f => [f.frame.cutX, f.frame.cutY, f.frame.cutWidth, f.frame.cutHeight]);
              return {key: a.key, shown, times, cells};
            });
            resolve(tags);
          } catch (e) { reject(String(e)); }
        },
      },
    });
  });
  return out;
}"""

PIXI_RUN = """async () => {
  const sheet = await PIXI.Assets.load('/sheet/sheet.pixi.json');
  return Object.entries(sheet.animations).map(([key, textures]) => ({
    key,
    cells: textures.map(t => [t.frame.x, t.frame.y, t.frame.width, t.frame.height]),
    anchor: textures.map(t => [t.defaultAnchor.x, t.defaultAnchor.y]),
    orig: textures.map(t => [t.orig.width, t.orig.height]),
    trim: textures.map(t => t.trim ? [t.trim.x, t.trim.y] : null),
  }));
}"""


def _missing() -> str | None:
    for f in (PHASER, PIXI):
        if not f.is_file():
            return f"{f.relative_to(ROOT)} (make test fetches it: python3 scripts/fetch_engines.py)"
    if not Path(CHROMIUM).exists() and not shutil.which("chromium"):
        return f"Debian's Chromium at {CHROMIUM}"
    return None


@pytest.fixture(scope="module")
def sheet_zip() -> dict[str, bytes]:
    """An 8-direction walk of the shipped walker, three times a direction, trimmed and padded,
    with its pivot at the bottom centre: the zip's files by name."""
    doc = {
        "mesh": {"glb": base64.b64encode(walker_glb()).decode()},
        "image": {"width": 48, "height": 48, "background": [0, 0, 0, 0]},
        "turntable": {"frames": 8},
        "animation": {"times": [0.0, 0.2, 0.5]},
        "sheet": {"trim": True, "padding": 1, "pivot": "bottom_center"},
    }
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        r = c.post("/v1/render", json=doc, headers={"Accept": "application/zip"})
    assert r.status_code == 200, r.text[:300]
    z = zipfile.ZipFile(io.BytesIO(r.content))
    return {name: z.read(name) for name in z.namelist()}


@pytest.fixture(scope="module")
def engines(browser: Any) -> Any:  # noqa: F811
    """Chromium (test_preview's) with the engines fetched: a missing piece fails, naming it."""
    missing = _missing()
    if missing is not None:
        pytest.fail(f"the engine tests need {missing}")
    return browser


def _run(chromium: Any, engine: Path, files: dict[str, bytes], script: str) -> Any:
    page = chromium.new_page()

    def route(r: Any) -> None:
        path = r.request.url.removeprefix(ORIGIN)
        if path == "/":
            r.fulfill(status=200, content_type="text/html", body=PAGE)
        elif path == "/engine.js":
            r.fulfill(status=200, content_type="text/javascript", body=engine.read_bytes())
        elif path.startswith("/sheet/") and path.removeprefix("/sheet/") in files:
            name = path.removeprefix("/sheet/")
            kind = "image/png" if name.endswith(".png") else "application/json"
            r.fulfill(status=200, content_type=kind, body=files[name])
        else:
            r.fulfill(status=404, body="")

    page.route(f"{ORIGIN}/**", route)
    page.goto(ORIGIN + "/")
    try:
        return page.evaluate(script)
    finally:
        page.close()


def _expected(files: dict[str, bytes]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    sheet = json.loads(files["sheet.json"])
    return sheet, sheet["meta"]["frameTags"]


def test_phaser_plays_every_tag_of_sheet_json(engines: Any, sheet_zip: dict[str, bytes]) -> None:
    sheet, tags = _expected(sheet_zip)
    got = {t["key"]: t for t in _run(engines, PHASER, sheet_zip, PHASER_RUN)}
    names = [t["name"] for t in tags]
    assert sorted(got) == sorted(names)
    assert set(names) == {f"clip0_{d}" for d in ("S", "SW", "W", "NW", "N", "NE", "E", "SE")}
    for tag in tags:
        frames = sheet["frames"][tag["from"] : tag["to"] + 1]
        played = got[tag["name"]]
        # the right cells, in order (Phaser looks frames up by Aseprite's "0", "1", ...)
        assert played["shown"] == [f["filename"] for f in frames], tag
        assert played["cells"] == [
            [f["frame"]["x"], f["frame"]["y"], f["frame"]["w"], f["frame"]["h"]] for f in frames
        ]
        # each shown for the clip's own time (the gaps between the sampled times)
        for t, f in zip(played["times"], frames, strict=True):
            assert abs(t - f["duration"]) <= 1, (tag["name"], played["times"])


def test_pixi_reads_every_animation_of_sheet_pixi_json(
    engines: Any, sheet_zip: dict[str, bytes]
) -> None:
    sheet, tags = _expected(sheet_zip)
    pixi = json.loads(sheet_zip["sheet.pixi.json"])
    got = {t["key"]: t for t in _run(engines, PIXI, sheet_zip, PIXI_RUN)}
    assert sorted(got) == sorted(t["name"] for t in tags)
    src = sheet["frames"][0]["sourceSize"]
    for tag in tags:
        frames = sheet["frames"][tag["from"] : tag["to"] + 1]
        read = got[tag["name"]]
        assert read["cells"] == [
            [f["frame"]["x"], f["frame"]["y"], f["frame"]["w"], f["frame"]["h"]] for f in frames
        ]
        # the pivot as Pixi's anchor, of the untrimmed source, and the trim it restores
        assert read["anchor"] == [[0.5, 1.0]] * len(frames)
        assert read["orig"] == [[src["w"], src["h"]]] * len(frames)
        spot = frames[0]["spriteSourceSize"]
        assert read["trim"] == [[spot["x"], spot["y"]]] * len(frames)
    assert pixi["meta"]["image"] == "sprite_sheet.png"


GODOT3 = shutil.which("godot3-server") or "/usr/bin/godot3-server"
GODOT3_CHECK = """extends SceneTree

func _init():
\tvar frames = ResourceLoader.load("res://sheet.godot3.tres")
\tif frames == null:
\t\tprint("LOAD FAILED")
\t\tquit(1)
\t\treturn
\tfor name in frames.get_animation_names():
\t\tvar cells = []
\t\tfor k in range(frames.get_frame_count(name)):
\t\t\tvar t = frames.get_frame(name, k)
\t\t\tcells.append([t.region.position.x, t.region.position.y, t.region.size.x, t.region.size.y,
\t\t\t\tt.margin.position.x, t.margin.position.y, t.get_width(), t.get_height(),
\t\t\t\tt.atlas != null])
\t\tprint("ANIM ", to_json({"name": name, "speed": frames.get_animation_speed(name), "cells": cells}))
\tprint("OFFSET ", to_json([frames.get_meta("offset").x, frames.get_meta("offset").y]))
\tquit(0)
"""


def run_godot3(
    files: dict[str, bytes], script: str, tmp_path: Path
) -> tuple[list[dict[str, Any]], str]:
    """Debian's Godot 3 (godot3-server, headless) runs `script` in a project of `files`: the
    records it prints as `ANIM <json>` lines, and its whole output."""
    import subprocess

    if not Path(GODOT3).exists():
        pytest.fail("the Godot 3 test needs Debian's godot3-server (make test installs it)")
    project = tmp_path / "project"
    project.mkdir()
    (project / "project.godot").write_text(
        'config_version=4\n\n[application]\n\nconfig/name="check"\n'
    )
    for name, data in files.items():
        (project / name).write_bytes(data)
    (project / "check.gd").write_text(script)
    run = subprocess.run(
        [GODOT3, "--path", str(project), "-s", "check.gd"],
        capture_output=True, text=True, timeout=120, env={"HOME": str(tmp_path), "PATH": "/usr/bin:/bin"},
    )  # fmt: skip
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    anims = [json.loads(x[5:]) for x in run.stdout.splitlines() if x.startswith("ANIM ")]
    return anims, run.stdout


def test_godot3_loads_every_animation_of_sheet_godot3_tres(
    sheet_zip: dict[str, bytes], tmp_path: Path
) -> None:
    """Debian's Godot 3 (godot3-server, headless) loads the SpriteFrames resource beside the
    sheet image: an animation a tag, each frame the tag's cell as an AtlasTexture region whose
    margin gives it back its untrimmed size, the clip's speed, and the pivot's offset."""

    sheet, tags = _expected(sheet_zip)
    files = {name: sheet_zip[name] for name in ("sprite_sheet.png", "sheet.godot3.tres")}
    anims, stdout = run_godot3(files, GODOT3_CHECK, tmp_path)
    got = {a["name"]: a for a in anims}
    assert sorted(got) == sorted(t["name"] for t in tags)
    src = sheet["frames"][0]["sourceSize"]
    for tag in tags:
        frames = sheet["frames"][tag["from"] : tag["to"] + 1]
        read = got[tag["name"]]
        assert [c[:4] for c in read["cells"]] == [
            [f["frame"]["x"], f["frame"]["y"], f["frame"]["w"], f["frame"]["h"]] for f in frames
        ]
        spot = frames[0]["spriteSourceSize"]
        assert all(c[4:6] == [spot["x"], spot["y"]] for c in read["cells"])
        assert all(c[6:8] == [src["w"], src["h"]] and c[8] for c in read["cells"])  # untrimmed
        assert abs(read["speed"] - 1000 / frames[0]["duration"]) < 1e-3
    offset = json.loads(next(x for x in stdout.splitlines() if x.startswith("OFFSET "))[7:])
    assert offset == [0.0, -src["h"] / 2]  # the bottom centre on the node's position


def _tres(text: str) -> tuple[list[tuple[str, dict[str, str], dict[str, str]]], list[str]]:
    """A small reader of Godot's text resource format (docs: "TSCN file format"): sections
    `[tag key=value ...]`, then `key = value` lines up to the next section; a value may run over
    lines while its brackets are open. Returns the sections and every problem found."""
    import re

    sections: list[tuple[str, dict[str, str], dict[str, str]]] = []
    problems: list[str] = []
    lines = text.split("\n")
    k = 0
    while k < len(lines):
        line = lines[k]
        k += 1
        if not line.strip():
            continue
        head = re.fullmatch(r"\[(\w+)((?: \w+=(?:\"[^\"]*\"|[\w.]+))*)\]", line)
        if head:
            attrs = dict(re.findall(r"(\w+)=(\"[^\"]*\"|[\w.]+)", head.group(2)))
            sections.append((head.group(1), attrs, {}))
            continue
        prop = re.fullmatch(r"([\w/]+) = (.*)", line)
        if not prop or not sections:
            problems.append(f"line {k}: {line[:60]!r} is neither a section nor a property")
            continue
        value = prop.group(2)
        while value.count("[") + value.count("{") + value.count("(") > value.count(
            "]"
        ) + value.count("}") + value.count(")"):
            if k >= len(lines):
                problems.append(f"{prop.group(1)}: brackets never closed")
                break
            value += "\n" + lines[k]
            k += 1
        sections[-1][2][prop.group(1)] = value
    return sections, problems


def test_sheet_tres_is_a_godot4_sprite_frames_resource(sheet_zip: dict[str, bytes]) -> None:
    """Godot 4 is not installable here: sheet.tres is read by the format's documented grammar
    (format=3, string ids, StringName animation names, frame dictionaries of duration and
    texture) and every reference checked."""
    import re

    sheet, tags = _expected(sheet_zip)
    sections, problems = _tres(sheet_zip["sheet.tres"].decode())
    assert not problems, problems
    kind, head, _ = sections[0]
    assert kind == "gd_resource" and head["type"] == '"SpriteFrames"' and head["format"] == "3"
    ext = [s for s in sections if s[0] == "ext_resource"]
    sub = [s for s in sections if s[0] == "sub_resource"]
    assert int(head["load_steps"]) == len(ext) + len(sub) + 1
    assert ext[0][1]["type"] == '"Texture2D"' and ext[0][1]["path"] == '"res://sprite_sheet.png"'
    ids = {s[1]["id"].strip('"') for s in sub}
    for _, attrs, props in sub:
        assert attrs["type"] == '"AtlasTexture"'
        assert props["atlas"] == 'ExtResource("1")'
        assert re.fullmatch(r"Rect2\(\d+, \d+, \d+, \d+\)", props["region"])
    resource = next(s for s in sections if s[0] == "resource")[2]
    animations = resource["animations"]
    used = set(re.findall(r'SubResource\("([^"]+)"\)', animations))
    assert used <= ids and used
    names = re.findall(r'"name": &"([^"]+)"', animations)
    assert sorted(names) == sorted(t["name"] for t in tags)
    assert len(re.findall(r'"duration": [\d.]+', animations)) == len(sheet["frames"])
    assert re.fullmatch(r"Vector2\(-?[\d.]+, -?[\d.]+\)", resource["metadata/offset"])


# Phaser draws one sprite a tag, each at its first frame, with the frame's pivot (sheet.json's
# `pivot`, which Phaser makes the origin) on the sprite's position, into a 2D canvas
PHASER_FEET = """async () => new Promise((resolve, reject) => {
  const W = 640, Y = 150;
  const game = new Phaser.Game({
    type: Phaser.CANVAS, width: W, height: 200, banner: false, audio: {noAudio: true},
    transparent: true, render: {antialias: false, pixelArt: true},
    scene: {
      preload() { this.load.aseprite('hero', '/sheet/sprite_sheet.png', '/sheet/sheet.json'); },
      create() {
        try {
          const tags = this.cache.json.get('hero').meta.frameTags;
          const placed = tags.map((t, k) => {
            const x = 80 + k * 150;
            const s = this.add.sprite(x, Y, 'hero', String(t.from));
            return {name: t.name, x, originY: s.originY};
          });
          game.events.once('postrender', () => {
            const g = game.canvas.getContext('2d');
            const px = g.getImageData(0, 0, W, 200).data;
            resolve(placed.map(p => {
              let lowest = -1;
              for (let y = 0; y < 200; y++) {
                for (let x = p.x - 70; x < p.x + 70; x++) {
                  if (px[(y * W + x) * 4 + 3] > 0) { lowest = y; break; }
                }
              }
              return {...p, y: Y, feet: lowest + 1};
            }));
          });
        } catch (e) { reject(String(e)); }
      },
    },
  });
})"""


def test_phaser_stands_the_feet_on_the_sprites_position(engines: Any, assets: Path) -> None:
    """A standing character, seen level through an orthographic lens (a sprite game's usual
    camera), drawn by Phaser with the pivot each frame reports: in every direction the lowest
    opaque pixel's bottom edge is the sprite's position, within 1 px. (Through a perspective
    lens the nearer foot falls a little below the ground under the root: 1.6 px at 128 px.)"""
    robot = (assets / "RobotExpressive.glb").read_bytes()
    doc = {
        "mesh": {"glb": base64.b64encode(robot).decode()},
        "image": {"width": 128, "height": 128, "background": [0, 0, 0, 0]},
        "camera": {"projection": "orthographic"},
        "turntable": {"frames": 4, "elevation": 0},
        "animation": {"name": "Idle", "frames": 1},
    }
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        r = c.post("/v1/render", json=doc, headers={"Accept": "application/zip"})
    assert r.status_code == 200, r.text[:300]
    z = zipfile.ZipFile(io.BytesIO(r.content))
    files = {name: z.read(name) for name in z.namelist()}
    got = _run(engines, PHASER, files, PHASER_FEET)
    assert [g["name"] for g in got] == [f"Idle_{d}" for d in ("S", "W", "N", "E")]
    for g in got:
        assert g["originY"] != 0.5, g  # the pivot was read (Phaser's default origin is 0.5)
        assert abs(g["feet"] - g["y"]) <= 1.0, g
