"""The preview page as an artist's workbench (issue 37), in Debian's Chromium on the real
service: work that survives a reload, undo and redo, models stored once and kept looks, every
download the API's own answer, sheet and band controls, phones and wide screens, the first
visit, and the guide's screenshots (docs/preview.md), taken again and compared. The browser
and page fixtures are test_preview.py's."""

from __future__ import annotations

import base64
import json
import shutil
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from renderer.images import decode_image
from tests.conftest import ROOT
from tests.test_preview import ARTIFACTS, browser, final_pixels, page, wait_rendered

__all__ = ["browser", "page"]  # the fixtures, used by name


# ------------------------------------------------------------- the page as an artist's workbench


def _split_glb(glb: Path, out: Path) -> list[Path]:
    """The .glb as Blender's "glTF Separate" export writes it: a .gltf, its buffer as a .bin
    and each image as its own PNG, named by URIs."""
    import struct

    data = glb.read_bytes()
    n = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + n])
    binary = data[20 + n + 8 :]
    views = doc["bufferViews"]
    for k, image in enumerate(doc.get("images", [])):
        view = views[image.pop("bufferView")]
        start = view.get("byteOffset", 0)
        name = f"texture_{k}.png"
        (out / name).write_bytes(binary[start : start + view["byteLength"]])
        image["uri"] = name
        image.pop("mimeType", None)
    doc["buffers"] = [{"uri": "model.bin", "byteLength": len(binary)}]
    (out / "model.bin").write_bytes(binary)
    (out / "model.gltf").write_text(json.dumps(doc))
    return [out / "model.gltf", out / "model.bin", *sorted(out.glob("texture_*.png"))]


def _upload(page: Any, *paths: Path) -> int:
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.set_input_files("#open-file", [str(p) for p in paths])
    return wait_rendered(page, seq)


def test_undo_and_redo_restore_the_bytes_of_each_step(page: Any) -> None:
    before = final_pixels(page)
    scene_before = page.evaluate("window.toonlit.state.scene")
    assert page.locator("#undo").is_disabled()
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.get_by_label("Colour colour").first.evaluate(
        "(e) => { e.value = '#00ff40'; e.dispatchEvent(new Event('input', {bubbles: true})); }"
    )
    seq = wait_rendered(page, seq)
    after = final_pixels(page)
    assert np.any(before != after)
    page.locator("#final").focus()
    page.keyboard.press("Control+z")
    seq = wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene") == scene_before
    assert (final_pixels(page) == before).all()
    page.keyboard.press("Control+Shift+z")
    seq = wait_rendered(page, seq)
    assert (final_pixels(page) == after).all()
    page.click("#undo")
    wait_rendered(page, seq)
    assert (final_pixels(page) == before).all() and page.locator("#undo").is_disabled()


def test_a_look_survives_a_model_change_and_a_refused_model_changes_nothing(
    page: Any, assets: Path, tmp_path: Path
) -> None:
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.click("#use-look")
    seq = wait_rendered(page, seq)
    page.get_by_label("Shadow colour colour").evaluate(
        "(e) => { e.value = '#204080'; e.dispatchEvent(new Event('input', {bubbles: true})); }"
    )
    seq = wait_rendered(page, seq)
    page.get_by_label("Ambient (0-255)").fill("40")
    wait_rendered(page, seq)
    look = page.evaluate("window.toonlit.state.scene.look")
    assert look["shadow"][:3] == [32, 64, 128] and look["ambient"] == 40
    _upload(page, assets / "Duck.glb")
    assert page.evaluate("window.toonlit.state.scene.look") == look
    assert page.evaluate("window.toonlit.state.uploads") == 1
    shown = final_pixels(page)
    # a file the service refuses: the problem is shown, the model and look stay
    bad = tmp_path / "broken.glb"
    bad.write_bytes(b"glTF\x02\x00\x00\x00" + b"\x00" * 16)
    page.set_input_files("#open-file", str(bad))
    # the refusal's status ("storing broken.glb…" comes first, while it is sent)
    page.wait_for_function("document.getElementById('status').textContent.includes('broken.glb: ')")
    assert page.evaluate("window.toonlit.state.meshFile.name") == "Duck.glb"
    assert page.evaluate("window.toonlit.state.scene.look") == look
    assert page.locator("#errors p").count() >= 1
    # tweaks send the scene alone: the model was stored once
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.get_by_label("Ambient (0-255)").fill("60")
    wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.uploads") == 1
    assert np.any(final_pixels(page) != shown)


def test_a_gltf_with_its_files_renders_like_its_glb(
    page: Any, assets: Path, tmp_path: Path
) -> None:
    _upload(page, assets / "Duck.glb")
    glb = final_pixels(page)
    files = _split_glb(assets / "Duck.glb", tmp_path)
    assert len(files) == 3  # .gltf, .bin and the Duck's PNG
    _upload(page, *files)
    assert page.evaluate("window.toonlit.state.meshFile.name") == "model.gltf"
    assert (final_pixels(page) == glb).all()


def test_save_and_download_image_are_what_the_api_answers(
    page: Any, assets: Path, live_server: str, tmp_path: Path
) -> None:
    import urllib.request

    _upload(page, assets / "Duck.glb")
    with page.expect_download() as saved:
        page.click("#download-json")
    scene_file = tmp_path / "scene.json"
    saved.value.save_as(scene_file)
    with page.expect_download() as image:
        page.click("#download-image")
    png = tmp_path / "final.png"
    image.value.save_as(png)
    req = urllib.request.Request(
        live_server + "/v1/render",
        data=scene_file.read_bytes(),
        headers={"Content-Type": "application/json", "Accept": "image/png"},
    )
    with urllib.request.urlopen(req, timeout=120) as resp:
        answer = resp.read()
    assert png.read_bytes() == answer
    # and Open takes the scene file back
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.set_input_files("#open-file", str(scene_file))
    wait_rendered(page, seq)
    assert decode_image(answer, ("final",)).tolist() == final_pixels(page).tolist()


def test_a_superseded_request_is_cancelled(page: Any) -> None:
    aborted: list[str] = []
    page.on(
        "requestfailed",
        lambda r: aborted.append(r.url) if "/v1/render" in r.url else None,
    )
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.evaluate("() => { window.toonlit.render(); window.toonlit.render(); }")
    wait_rendered(page, seq)
    assert aborted, "the first of two renders was not cancelled"


def test_sheet_controls_and_downloads_are_what_the_api_answers(
    page: Any, live_server: str, tmp_path: Path
) -> None:
    """Directions make a sheet; the zip and animated PNG buttons save the API's own answer for
    the page's scene, byte for byte."""
    import urllib.request

    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.locator("[data-loc='turntable.frames']").select_option("4")
    seq = wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene.turntable.frames") == 4
    page.get_by_label("Padding (px)").fill("2")
    wait_rendered(page, seq)
    scene = page.evaluate("window.toonlit.state.scene")
    assert scene["sheet"]["padding"] == 2
    for button, accept in (("#download-zip", "application/zip"), ("#download-apng", "image/apng")):
        with page.expect_download() as got:
            page.click(button)
        path = tmp_path / got.value.suggested_filename
        got.value.save_as(path)
        req = urllib.request.Request(
            live_server + "/v1/render",
            data=json.dumps(scene).encode(),
            headers={"Content-Type": "application/json", "Accept": accept},
        )
        with urllib.request.urlopen(req, timeout=120) as resp:
            assert path.read_bytes() == resp.read(), accept
    with zipfile.ZipFile(tmp_path / "render.zip") as z:
        names = set(z.namelist())
    assert {"sprite_sheet.png", "sheet.json", "sheet.pixi.json", "sheet.tres"} <= names


def test_on_a_phone_the_image_stays_in_view_and_targets_are_large(
    browser: Any, live_server: str
) -> None:
    pg = browser.new_page(viewport={"width": 390, "height": 844}, bypass_csp=True)
    pg.goto(live_server + "/")  # the first visit: a look on the Milk Truck
    wait_rendered(pg, 0)
    ambient = pg.get_by_label("Ambient (0-255)")
    ambient.scroll_into_view_if_needed()
    ambient.focus()
    box = pg.evaluate(
        "(() => { const r = document.getElementById('final').getBoundingClientRect();"
        " return [r.top, r.bottom, r.height, window.innerHeight]; })()"
    )
    top, bottom, height, inner = box
    assert height > 100 and top >= -1 and bottom <= inner + 1, box  # the image in the viewport
    small = pg.evaluate(
        """() => [...document.querySelectorAll('#look-panel button, #look-panel select, #look-panel input')]
            .filter(e => e.offsetParent !== null)
            .filter(e => { const r = e.getBoundingClientRect(); return Math.min(r.width, r.height) < 31.5; })
            .map(e => e.outerHTML.slice(0, 60))"""
    )
    assert small == []
    pg.close()


def test_on_a_wide_screen_the_image_is_shown_at_its_own_size(page: Any) -> None:
    size = page.evaluate(
        "(() => { const i = document.getElementById('final'); return [i.clientWidth, i.naturalWidth]; })()"
    )
    assert size[0] == size[1] == 512


def test_bands_an_artist_edits(page: Any) -> None:
    """Listed in order; Add band splits the widest band in a colour that shows; the shadow
    colour stays editable once the bands are the look's; an edge's softness reaches the
    ramp."""
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.click("#use-look")
    seq = wait_rendered(page, seq)
    page.click("#add-band")
    seq = wait_rendered(page, seq)
    stops = page.evaluate("window.toonlit.state.scene.look.bands.stops")
    # the first of the two widest bands, [0, 0.5), split at its middle
    assert [st["at"] for st in stops] == sorted(st["at"] for st in stops) == [0.0, 0.25, 0.5]
    new, below = stops[1]["color"], stops[0]["color"]
    assert max(abs(a - b) for a, b in zip(new[:3], below[:3], strict=True)) >= 40
    # the shadow colour: the darkest band's, still in the panel
    page.get_by_label("Shadow colour colour").evaluate(
        "(e) => { e.value = '#102030'; e.dispatchEvent(new Event('input', {bubbles: true})); }"
    )
    seq = wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene.look.bands.stops[0].color")[:3] == [16, 32, 48]
    before = final_pixels(page)
    page.get_by_label("band 1 edge softness").fill("0.3")
    page.get_by_label("band 1 edge softness").dispatch_event("change")
    wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene.look.bands.stops[1].soft") == 0.3
    after = final_pixels(page)
    colours = lambda img: len(np.unique(img.reshape(-1, 4), axis=0))  # noqa: E731
    assert colours(after) > colours(before)  # the soft edge's blend: more colours


def test_an_orbit_is_a_custom_view_one_undo_away_and_the_histogram_has_the_bands_colours(
    page: Any,
) -> None:
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.click("#use-look")
    seq = wait_rendered(page, seq)
    # the bars take the colours of the texels they select, from the look's expansion
    colours = page.evaluate(
        """() => { const c = document.getElementById('histogram'); const g = c.getContext('2d');
            const d = g.getImageData(0, 0, c.width, c.height - 16).data; const seen = new Set();
            for (let i = 0; i < d.length; i += 4) if (d[i + 3]) seen.add(`${d[i]},${d[i + 1]},${d[i + 2]}`);
            return [...seen]; }"""
    )
    assert "136,153,170" not in colours and len(colours) >= 2, colours  # not the one grey
    camera = page.evaluate("window.toonlit.state.scene.camera")
    box = page.locator("#final").bounding_box()
    page.mouse.move(box["x"] + 100, box["y"] + 100)
    page.mouse.down()
    for k in range(5):
        page.mouse.move(box["x"] + 110 + 10 * k, box["y"] + 100)
    page.mouse.up()
    seq = wait_rendered(page, seq)
    menu = page.locator("[data-loc='camera.view']")
    assert menu.input_value() == "(placed)"
    assert menu.locator("option:checked").inner_text() == "custom"
    page.click("#undo")  # the whole drag is one step
    wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene.camera") == camera


def test_the_page_opens_on_a_look_on_a_real_model(browser: Any, live_server: str) -> None:
    """A first visit: the Milk Truck in the cel look, outlined, the registers folded away; New
    comes back to it."""
    pg = browser.new_page(viewport={"width": 1400, "height": 1000}, bypass_csp=True)
    pg.goto(live_server + "/")
    wait_rendered(pg, 0)
    state = pg.evaluate("window.toonlit.state.scene")
    assert state["look"] == {"kind": "cel"} and "outline" in state
    assert pg.evaluate("window.toonlit.state.meshFile.name") == "CesiumMilkTruck.glb"
    assert pg.evaluate("document.getElementById('advanced').open") is False
    pixels = final_pixels(pg)
    assert (pixels[..., 3] > 0).mean() > 0.1  # the truck, not an empty image
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    pg.screenshot(path=str(ARTIFACTS / "preview-first.png"))
    pg.close()


# ------------------------------------------------------------- the guide's screenshots

GUIDE = ROOT / "docs"


def _guide_steps(pg: Any, name: str) -> None:
    if name == "guide-bands":
        # a third band, its edge softened, and the shadow colour warmer
        seq = pg.evaluate("Number(document.body.dataset.rendered)")
        pg.click("#add-band")
        seq = wait_rendered(pg, seq)
        pg.get_by_label("band 2 edge softness").fill("0.2")
        pg.get_by_label("band 2 edge softness").dispatch_event("change")
        seq = wait_rendered(pg, seq)
        pg.get_by_label("Shadow colour colour").evaluate(
            "(e) => { e.value = '#8a6aa0'; e.dispatchEvent(new Event('input', {bubbles: true})); }"
        )
        wait_rendered(pg, seq)


@pytest.mark.parametrize(
    ("name", "width", "height"),
    [
        ("guide-first", 1400, 900),
        ("guide-bands", 1400, 900),
        ("guide-tablet", 800, 900),
        ("guide-phone", 390, 844),
    ],
)
def test_the_guides_screenshots_are_what_the_page_shows(
    browser: Any, live_server: str, name: str, width: int, height: int
) -> None:
    """docs/preview.md's "The page in five minutes" shows these: the page as a first visit
    sees it, after the band edits the guide makes, and on a phone. Each is taken again here and
    compared with the one in docs/ (at most 3% of pixels differ by more than 24 levels: text
    antialiasing aside, the page looks as the guide shows). TOONLIT_UPDATE_GUIDE=1 (make
    guide) writes them instead, when the page changes on purpose."""
    import os

    from PIL import Image

    pg = browser.new_page(viewport={"width": width, "height": height}, bypass_csp=True)
    pg.goto(live_server + "/")
    wait_rendered(pg, 0)
    _guide_steps(pg, name)
    pg.mouse.move(0, 0)
    shot = ARTIFACTS / f"{name}.png"
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    pg.screenshot(path=str(shot))
    pg.close()
    want = GUIDE / f"{name}.png"
    if os.environ.get("TOONLIT_UPDATE_GUIDE"):
        shutil.copyfile(shot, want)
        return
    got = np.asarray(Image.open(shot).convert("RGB"), dtype=int)
    ref = np.asarray(Image.open(want).convert("RGB"), dtype=int)
    assert got.shape == ref.shape, (got.shape, ref.shape)
    differ = (np.abs(got - ref).max(axis=-1) > 24).mean()
    assert differ <= 0.03, (
        f"{name}: {differ:.1%} of pixels differ from docs/{name}.png (make guide)"
    )


def test_look_presets_apply_to_any_model(page: Any, assets: Path) -> None:
    """A built-in look and one the user saved by name, applied after a model change."""
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.click("#use-look")
    seq = wait_rendered(page, seq)
    page.locator("#look-preset").select_option("builtin:soft shadow")
    seq = wait_rendered(page, seq)
    look = page.evaluate("window.toonlit.state.scene.look")
    assert look["bands"]["stops"][1]["soft"] == 0.3
    page.get_by_label("Ambient (0-255)").fill("30")
    seq = wait_rendered(page, seq)
    page.once("dialog", lambda d: d.accept("my soft look"))
    page.click("#save-look")
    mine = page.evaluate("window.toonlit.state.scene.look")
    seq = _upload(page, assets / "Duck.glb")
    page.locator("#look-preset").select_option("builtin:cel, two bands")
    seq = wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene.look") == {"kind": "cel"}
    page.locator("#look-preset").select_option("user:my soft look")
    wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene.look") == mine
    assert page.evaluate("window.toonlit.state.meshFile.name") == "Duck.glb"


def test_export_to_engine_saves_what_the_route_answers(
    page: Any, live_server: str, tmp_path: Path
) -> None:
    import urllib.request

    scene = page.evaluate("window.toonlit.state.scene")
    for target in ("threejs", "godot4"):
        with page.expect_download() as got:
            page.click(f"#export-{target}")
        path = tmp_path / got.value.suggested_filename
        got.value.save_as(path)
        req = urllib.request.Request(
            f"{live_server}/v1/export?target={target}",
            data=json.dumps(scene).encode(),
            headers={"Content-Type": "application/json"},
        )
        with urllib.request.urlopen(req, timeout=120) as resp:
            assert path.read_bytes() == resp.read(), target
        assert "README.txt" in zipfile.ZipFile(path).namelist()


def test_lighten_the_shadow_mixes_the_shadow_colour_towards_white(page: Any) -> None:
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.click("#use-look")
    seq = wait_rendered(page, seq)
    before = final_pixels(page)
    slider = page.get_by_label("lighten the shadow, percent")
    slider.evaluate(
        "(e) => { e.value = '50'; e.dispatchEvent(new Event('input', {bubbles: true})); }"
    )
    wait_rendered(page, seq)
    # halfway from the default shadow colour (170, 150, 200) to white
    assert page.evaluate("window.toonlit.state.scene.look.shadow") == [213, 203, 228, 255]
    after = final_pixels(page)
    covered = before[..., 3] > 0
    assert after[covered][..., :3].sum() > before[covered][..., :3].sum()  # lighter


def test_a_gltf_dropped_with_its_files_renders_like_its_glb(
    page: Any, assets: Path, tmp_path: Path
) -> None:
    """Drag and drop: the .gltf, its .bin and its PNG dropped on the page together (a
    DataTransfer of the three files, as a file manager's drop gives it) draw as the .glb does."""
    _upload(page, assets / "Duck.glb")
    glb = final_pixels(page)
    files = _split_glb(assets / "Duck.glb", tmp_path)
    payload = [{"name": f.name, "b64": base64.b64encode(f.read_bytes()).decode()} for f in files]
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.evaluate(
        """(files) => {
            const dt = new DataTransfer();
            for (const f of files) {
                const bytes = Uint8Array.from(atob(f.b64), (c) => c.charCodeAt(0));
                dt.items.add(new File([bytes], f.name));
            }
            document.dispatchEvent(new DragEvent('drop', { dataTransfer: dt, bubbles: true, cancelable: true }));
        }""",
        payload,
    )
    wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.meshFile.name") == "model.gltf"
    assert page.evaluate("window.toonlit.state.mesh.files.length") == 3
    assert (final_pixels(page) == glb).all()
